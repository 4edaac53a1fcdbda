"""Small, dependency-free helpers (atomic writes, hashing). Imports nothing of ours."""
