"""Repository style: no line of the sources, tests, benchmarks or figure scripts is over 120 characters."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The folders checked, relative to the repository root.
CHECKED_FOLDERS = ("src", "tests", "benchmarks", "docs/figures")
#: The files checked in them, by ending: source and configuration text (not images nor data).
CHECKED_SUFFIXES = (".py", ".toml", ".cfg", ".ini", ".sh", ".yaml", ".yml")
#: The longest line allowed, in characters (not bytes: "°" counts one).
MAX_LINE = 120


def long_lines(root: Path, folders=CHECKED_FOLDERS, limit: int = MAX_LINE) -> list[tuple[str, int, str]]:
    """(path relative to ``root``, line number from 1, line) of every line over ``limit`` characters.

    The files are those below ``folders`` ending in :data:`CHECKED_SUFFIXES`,
    outside hidden and ``__pycache__`` folders, read as UTF-8.
    """
    found = []
    for folder in folders:
        for path in sorted((root / folder).rglob("*")):
            relative = path.relative_to(root)
            if (not path.is_file() or path.suffix not in CHECKED_SUFFIXES
                    or any(part.startswith(".") or part == "__pycache__" for part in relative.parts)):
                continue
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
                if len(line) > limit:
                    found.append((relative.as_posix(), number, line))
    return found


def test_no_line_is_over_120_characters():
    found = [f"{path}:{number} ({len(line)} characters)" for path, number, line in long_lines(ROOT)]
    assert not found, "lines over 120 characters (rewrap them):\n" + "\n".join(found)


def test_the_check_names_file_and_line_of_a_long_line_only(tmp_path):
    (tmp_path / "src" / "pkg").mkdir(parents=True)
    (tmp_path / "src" / "pkg" / "a.py").write_text("x = 1\n" + "#" * 121 + "\n" + "#" * 120 + "\n", encoding="utf-8")
    (tmp_path / "src" / "b.toml").write_text("°" * 120 + "\n", encoding="utf-8")  # 240 bytes, 120 characters
    (tmp_path / "src" / "c.toml").write_text("°" * 121 + "\n", encoding="utf-8")
    (tmp_path / "src" / "d.png").write_bytes(b"\x89PNG" + b"\xff" * 300)  # not text: not read
    (tmp_path / "src" / "__pycache__").mkdir()
    (tmp_path / "src" / "__pycache__" / "e.py").write_text("#" * 200, encoding="utf-8")
    found = [(path, number, len(line)) for path, number, line in long_lines(tmp_path, ("src",))]
    assert found == [("src/c.toml", 1, 121), ("src/pkg/a.py", 2, 121)]

