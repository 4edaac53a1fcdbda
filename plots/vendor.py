"""Put the Vega, Vega-Lite and Vega-Embed builds inline into the plots page (plots/page.html).

DVC's own plots page loads the three libraries from a CDN, so without internet every chart is empty. Our page
carries them inline, unmodified, each in a ``<script data-vendored="<name>@<version>" data-sha256="...">``
block. To update them (BSD-3-Clause; record the new versions in plots/NOTICE)::

    npm pack vega@5 vega-lite@5 vega-embed@6          # in a scratch folder: three .tgz files
    python plots/vendor.py vega-*.tgz vega-lite-*.tgz vega-embed-*.tgz

Each block is replaced in place; a package without a block in the page is an error.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tarfile
from dataclasses import dataclass
from pathlib import Path

PAGE = Path(__file__).with_name("page.html")
#: the minified browser build of each package, inside its npm tarball
BUILDS = {
    "vega": "package/build/vega.min.js",
    "vega-lite": "package/build/vega-lite.min.js",
    "vega-embed": "package/build/vega-embed.min.js",
}
BLOCK = re.compile(r'<script data-vendored="(?P<name>[a-z-]+)@[^"]*" data-sha256="[0-9a-f]*">.*?</script>', re.S)


@dataclass(frozen=True)
class Bundle:
    name: str
    version: str
    licence: str
    code: str

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.code.encode("utf8")).hexdigest()

    def script_block(self) -> str:
        return f'<script data-vendored="{self.name}@{self.version}" data-sha256="{self.sha256}">{self.code}</script>'


def read_bundle(tarball: Path) -> Bundle:
    """The browser build of an npm tarball (``npm pack`` output) with its package's name, version and licence."""
    with tarfile.open(tarball) as tar:
        package = json.load(tar.extractfile("package/package.json"))
        code = tar.extractfile(BUILDS[package["name"]]).read().decode("utf8")
    if "</script" in code:
        raise ValueError(f"{tarball}: the build contains '</script' and cannot be inlined")
    return Bundle(package["name"], package["version"], package["license"], code)


def inline_bundles(page: str, bundles: list[Bundle]) -> str:
    """``page`` with each bundle's block replaced by its new build."""
    by_name = {b.name: b for b in bundles}
    found = {m["name"] for m in BLOCK.finditer(page)}
    missing = set(by_name) - found
    if missing:
        raise ValueError(f"{PAGE} has no vendored block for {sorted(missing)}")
    return BLOCK.sub(lambda m: by_name[m["name"]].script_block() if m["name"] in by_name else m[0], page)


def main(tarballs: list[str]) -> None:
    bundles = [read_bundle(Path(t)) for t in tarballs]
    PAGE.write_text(inline_bundles(PAGE.read_text(encoding="utf8"), bundles), encoding="utf8")
    for b in bundles:
        print(f"{b.name} {b.version} ({b.licence}) sha256 {b.sha256}")


if __name__ == "__main__":
    main(sys.argv[1:])
