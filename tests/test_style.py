"""Repository style: no line of the sources, tests, benchmarks or figure scripts is over 120 characters."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The folders checked, relative to the repository root.
CHECKED_FOLDERS = ("src", "tests", "benchmarks", "docs/figures")
#: The files checked in them, by ending: source and configuration text (not images nor data).
CHECKED_SUFFIXES = (".py", ".toml", ".cfg", ".ini", ".sh", ".yaml", ".yml")
#: The longest line allowed, in characters (not bytes: "°" counts one).
MAX_LINE = 120
#: Lines known to be longer, by file and text (stripped), left to be rewrapped where someone else was editing:
#: a line listed here that is no longer long fails the test, so that the list only shrinks.
KNOWN_LONG_LINES = {
    ("src/wingwatch/flight/plots.py",
     '"""Square limits round the leader and the (finite) slots, with a margin of a quarter of the extent (10 m at '
     'least)."""'),
}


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


def test_no_line_is_over_120_characters_but_the_known_ones():
    found = long_lines(ROOT)
    unknown = [f"{path}:{number} ({len(line)} characters)" for path, number, line in found
               if (path, line.strip()) not in KNOWN_LONG_LINES]
    assert not unknown, "lines over 120 characters (rewrap them):\n" + "\n".join(unknown)
    gone = KNOWN_LONG_LINES - {(path, line.strip()) for path, _, line in found}
    assert not gone, f"no longer over 120 characters, remove from KNOWN_LONG_LINES: {sorted(gone)}"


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

