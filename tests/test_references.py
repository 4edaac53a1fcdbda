"""The repository is self-contained: what its text cites is in it, and it names no machine or issue tracker.

Three scans over the text files git knows (tracked, plus new files it does not ignore):

* every path-like reference (``docs/reference/model.md §4``, ``pipeline/models/gcpa.py``, a Markdown link)
  names a file of the repository, and a ``<page>.md §<section>`` reference names a heading of that page.
  Outputs are not in a fresh checkout, so a path is also accepted when ``dvc.yaml`` declares it (an ``outs``,
  ``metrics`` or ``plots`` entry, ``${...}`` read as a wildcard) or when it lies under a folder the pipeline
  and the benchmarks write (:data:`GENERATED_PREFIXES`). Not references: a path given to a command-line option
  (``--out reports/x.png``, an example of a command) and, in Python, a string literal that is only a path
  (data the code or a test creates). The fact-sheet names the reference pages replace
  (:data:`RETIRED_NAMES`) and the pages' own names must not be cited bare: a reader could not find them;
* no file names an absolute path of the machine the project was built on, or the shared folder beside it;
* no product file (code, params, the pipeline definition, docs) cites an issue of the project's tracker. A
  reference into another repository, ``owner/repo#12``, is a citation and allowed.

``reports/`` is not scanned: the reports are written by the stages and benchmarks, so they follow the code
when they are regenerated (:data:`PENDING_PREFIXES`).
"""

from __future__ import annotations

import fnmatch
import re
import subprocess
from functools import lru_cache
from pathlib import Path, PurePosixPath
from typing import Callable, Iterable

import pytest

REPO = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve().relative_to(REPO).as_posix()

#: the text files scanned: by suffix, or by name
TEXT_SUFFIXES = (".py", ".md", ".yaml", ".yml", ".sh", ".toml", ".txt", ".cfg", ".ini")
TEXT_NAMES = ("Makefile", ".gitignore", ".dvcignore", "config")  # config: .dvc/config
#: folders the pipeline (DVC outputs, run folders) and the benchmarks write into: a reference there names an output
GENERATED_PREFIXES = ("data/", "models/", "metrics/", "runs/", "build/", "dvclive/", "bench/results/")
#: top-level folders a path-like reference starts with
ROOTS = ("docs", "reports", "pipeline", "bench", "stages", "tests", "experiments", "metrics", "data", "models")
#: names of the external fact sheets the reference pages were written from (never cited), and the pages' names
RETIRED_NAMES = ("formats.md", "models.md", "conditions.md", "paper.tex")
REFERENCE_PAGES = ("raw_formats.md", "datasets.md", "model.md", "paper.md")
#: files not scanned: generated reports (they follow the code when regenerated)
PENDING = frozenset()
PENDING_PREFIXES: tuple[str, ...] = ()

PATH_RE = re.compile(r"(?<![\w./<>{}$-])((?:" + "|".join(ROOTS) + r")/[\w./*-]*\w\.\w+)`{0,2}"
                     r"(?:\s*(§\s?[A-Z]?\d+(?:\.\d+)*))?")
#: an upper-case word standing for a name: ``reports/DATASET.md``, ``metrics/D.json``
PLACEHOLDER_RE = re.compile(r"(?<![A-Za-z])(?:[A-Z]|[A-Z]{3,})(?![A-Za-z])")
#: what is not a citation: a command-line option's argument, and (in Python) a string literal that is a bare path
OPTION_ARG_RE = re.compile(r"--[\w-]+[ =]\S+")
PATH_LITERAL_RE = re.compile(r"""(["'])(?:""" + "|".join(ROOTS) + r""")/[^"'\s]*\1""")
BARE_RE = re.compile(r"(?<![\w/.-])(" + "|".join(re.escape(n) for n in RETIRED_NAMES + REFERENCE_PAGES) + r")\b")
LINK_RE = re.compile(r"\]\(([^)\s#:]+)(?:#[^)]*)?\)")
MACHINE_RE = re.compile(r"/work/|shared/reference")
#: "issue 12", "issues 3-4", "#12", "(#12)"; not "owner/repo#12", not "&#8212;", not a Markdown anchor "(#0-intro)"
ISSUE_RE = re.compile(r"\bissues?\s+#?\d+|(?<![\w/.&-])#\d+(?![\w-])", re.IGNORECASE)


@lru_cache(maxsize=1)
def repo_files() -> frozenset[str]:
    """Tracked files plus new files git does not ignore (repository-relative, POSIX)."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                             capture_output=True, text=True, check=True, timeout=30).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return frozenset(f for f in out.splitlines() if (REPO / f).is_file())


def pending(path: str) -> bool:
    return path in PENDING or path.startswith(PENDING_PREFIXES)


def text_files() -> list[str]:
    """Every scanned file except this one (its patterns spell what they look for) and the pending ones."""
    return sorted(f for f in repo_files() if (f.endswith(TEXT_SUFFIXES) or PurePosixPath(f).name in TEXT_NAMES)
                  and f != THIS and not pending(f))


def product_files() -> list[str]:
    """What users read: code, params, dvc.yaml, docs; not the tests and their fixtures."""
    return [f for f in text_files() if not f.startswith("tests/")]


def numbered_lines(path: str) -> list[tuple[int, str]]:
    return list(enumerate((REPO / path).read_text(encoding="utf-8").splitlines(), 1))


@lru_cache(maxsize=None)
def page_headings(page: str) -> tuple[str, ...]:
    return tuple(line.lstrip("#").strip() for line in (REPO / page).read_text(encoding="utf-8").splitlines()
                 if line.startswith("#"))


def _yaml(name: str) -> dict:
    import yaml

    path = REPO / name
    return (yaml.safe_load(path.read_text(encoding="utf-8")) or {}) if path.exists() else {}


def _foreach_items(foreach, params: dict) -> list[tuple[str, object]]:
    """``(key, item)`` per instance of a ``foreach``: a list, a mapping, or ``${a.b}`` naming one in params."""
    if isinstance(foreach, str) and foreach.startswith("${"):
        node = params
        for part in foreach.strip("${}").split("."):
            node = node.get(part, {}) if isinstance(node, dict) else {}
        foreach = node
    if isinstance(foreach, dict):
        return list(foreach.items())
    return [(str(item), item) for item in foreach or ()]


def _instantiate(path: str, key: str | None = None, item: object = None) -> str:
    """``${key}``, ``${item}`` and ``${item.field}`` of a foreach instance; anything else becomes ``*``."""
    if key is not None:
        fields = item if isinstance(item, dict) else {}
        path = path.replace("${key}", key).replace("${item}", str(item))
        path = re.sub(r"\$\{item\.(\w+)\}", lambda m: str(fields.get(m.group(1), "*")), path)
    return re.sub(r"\$\{[^}]*\}", "*", path)


@lru_cache(maxsize=1)
def dvc_outputs() -> tuple[str, ...]:
    """Every ``outs`` / ``metrics`` / ``plots`` path of ``dvc.yaml``, one per foreach instance (globs)."""
    spec, params = _yaml("dvc.yaml"), _yaml("params.yaml")
    paths: list[str] = []

    def entries(body: dict) -> list[str]:
        return [str(p) for key in ("outs", "metrics", "plots") for e in body.get(key) or ()
                for p in (e if isinstance(e, dict) else [e])]

    for stage in (spec.get("stages") or {}).values():
        if "foreach" in stage:
            paths += [_instantiate(p, k, item) for k, item in _foreach_items(stage["foreach"], params)
                      for p in entries(stage.get("do") or {})]
        else:
            paths += [_instantiate(p) for p in entries(stage)]
    paths += [_instantiate(p) for p in entries({"plots": spec.get("plots")})]
    return tuple(paths)


def resolves(ref: str, files: frozenset[str], outputs: Iterable[str] = ()) -> bool:
    """``ref`` names a file or a folder of ``files``, a DVC output (or a file in one), or a generated folder.

    ``*`` in ``ref`` is a glob, and so is an upper-case placeholder word (``reports/DATASET.md``)."""
    if ref.startswith(GENERATED_PREFIXES) or ref in files or any(f.startswith(ref + "/") for f in files):
        return True
    pattern = PLACEHOLDER_RE.sub("*", ref)
    candidates = [*files, *outputs]
    if any(fnmatch.fnmatchcase(pattern, out) or fnmatch.fnmatchcase(out, pattern) for out in outputs):
        return True
    if any(ref.startswith(out + "/") for out in outputs):
        return True
    return "*" in pattern and any(fnmatch.fnmatchcase(f, pattern) for f in candidates)


def has_section(headings: Iterable[str], section: str) -> bool:
    """``§1.7`` / ``§A5``: some heading starts with that number (``1.7 Evaluation``, ``A5. Camera models``)."""
    code = re.escape(section.lstrip("§").strip())
    return any(re.match(code + r"(?:[.:\s]|$)", h) for h in headings)


def reference_problems(path: str, lines: Iterable[tuple[int, str]], files: frozenset[str],
                       headings_of: Callable[[str], tuple[str, ...]]) -> list[str]:
    """One message per reference of ``lines`` (of the file ``path``) that a reader could not follow."""
    bad = []
    outputs = dvc_outputs()
    for number, line in lines:
        where = f"{path}:{number}:"
        cited = OPTION_ARG_RE.sub(" ", line)
        if path.endswith(".py"):
            cited = PATH_LITERAL_RE.sub(" ", cited)
        for m in PATH_RE.finditer(cited):
            ref, section = m.group(1), m.group(2)
            if not resolves(ref, files, outputs):
                bad.append(f"{where} {ref} is not in the repository")
            elif section and ref in files and ref.endswith(".md") and not has_section(headings_of(ref), section):
                bad.append(f"{where} {ref} has no section {section}")
        for m in BARE_RE.finditer(line):
            if not line[: m.start()].endswith("docs/reference/"):
                bad.append(f"{where} bare {m.group(1)} (cite it as docs/reference/<page>.md)")
        if path.endswith(".md"):
            for m in LINK_RE.finditer(line):
                target = (PurePosixPath(path).parent / m.group(1)).as_posix()
                if not m.group(1).startswith(("http", "mailto")) and not resolves(_normal(target), files, outputs):
                    bad.append(f"{where} link {m.group(1)} is not in the repository")
    return bad


def _normal(path: str) -> str:
    parts: list[str] = []
    for part in path.split("/"):
        if part == "..":
            parts = parts[:-1]
        elif part not in ("", "."):
            parts.append(part)
    return "/".join(parts)


def test_every_cited_path_is_in_the_repository():
    files = repo_files()
    bad = [b for f in text_files() for b in reference_problems(f, numbered_lines(f), files, page_headings)]
    assert not bad, "references a reader of a fresh clone could not follow:\n" + "\n".join(bad)


def test_no_file_names_a_machine_path():
    bad = [f"{f}:{n}: {line.strip()}" for f in text_files() for n, line in numbered_lines(f)
           if MACHINE_RE.search(line)]
    assert not bad, "absolute machine paths or the shared folder:\n" + "\n".join(bad)


def test_no_product_file_cites_an_issue_number():
    bad = [f"{f}:{n}: {line.strip()}" for f in product_files() for n, line in numbered_lines(f)
           if ISSUE_RE.search(line)]
    assert not bad, "issue numbers in product files:\n" + "\n".join(bad)


@pytest.mark.parametrize(("page", "sections"), [
    ("docs/reference/raw_formats.md", ("A1", "A5", "A9", "A10", "B1", "B5", "B9", "C1", "C2")),
    ("docs/reference/datasets.md", ("0", "1.1", "1.6", "1.7", "1.8", "2.1", "2.5", "2.6", "3", "4")),
    ("docs/reference/model.md", ("1.1", "1.4", "1.7", "2", "3", "4", "5")),
    ("docs/reference/paper.md", ("3.1", "3.2.1", "3.3.1", "3.3.2", "3.4", "4.1", "4.2", "4.3", "4.4")),
])
def test_the_reference_pages_have_the_sections_code_cites(page, sections):
    assert page in repo_files()
    assert [s for s in sections if not has_section(page_headings(page), s)] == []


@pytest.mark.parametrize(("path", "line", "found"), [
    ("docs/x.md", "see docs/reference/model.md §4 and ``docs/reference/raw_formats.md`` §A5", []),
    ("docs/x.md", "see docs/reference/model.md §9", ["no section §9"]),
    ("docs/x.md", "see docs/reference/modle.md §4", ["modle.md is not in the repository"]),
    ("docs/x.md", "(formats.md A5), datasets.md §1.7", ["bare formats.md", "bare datasets.md"]),
    ("docs/x.md", "written to metrics/train/robotcar.json by the stage", []),
    ("docs/x.md", "the stage's report reports/robotcar_qualitative.png (a DVC output)", []),
    ("docs/x.md", "see reports/no_such_report.md", ["no_such_report.md is not in the repository"]),
    ("docs/x.md", "layouts: tests/fixtures/keys/cyclegan_*.json", []),
    ("docs/x.md", "templates: <run>/stereo/left/<t>.png, data/${item}/x.json", []),
    ("docs/x.md", "a [link](../docs/real_data.md#6-running) and a [broken one](nowhere.md)", ["link nowhere.md"]),
    ("bench/x.py", "    python bench/synthetic_pictures.py --out reports/figures/new_sheet.png", []),
    ("stages/x.py", '    help="Markdown report (reports/DATASET.md): paper-style tables."', []),
    ("docs/x.md", "outputs `metrics/D.json`; `reports/D_qualitative.png` per dataset D", []),
    ("docs/x.md", "the generator's image models/cyclegan/robotcar-night/latest_net_G_A.pth", []),
    ("tests/x.py", '    files = {"pipeline/models/net.py": "import torch"}', []),
    ("tests/x.py", '    raise DataError("see pipeline/models/nets.py")', ["nets.py is not in the repository"]),
])
def test_the_reference_scan_finds_what_it_should(path, line, found):
    bad = reference_problems(path, [(1, line)], repo_files(), page_headings)
    assert len(bad) == len(found) and all(s in b for s, b in zip(found, bad)), bad


@pytest.mark.parametrize(("line", "hit"), [
    ("Goal (issue 5): faster", True),
    ("see #12 for the discussion", True),
    ("issues 3 and 4", True),
    ("the maintainers' advice (nutonomy/nuscenes-devkit#124)", False),
    ("[Running](#6-running)", False),
    ("colour '#ff0000' and &#8212;", False),
])
def test_the_issue_pattern(line, hit):
    assert bool(ISSUE_RE.search(line)) is hit


def test_the_machine_pattern():
    assert MACHINE_RE.search("/" + "work/main/data") and MACHINE_RE.search("shared" + "/reference/x.md")
    assert not MACHINE_RE.search("dvc remote add -d storage /mnt/shared/dvc-cache")
