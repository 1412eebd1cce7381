"""A text file's write stopped part-way (a Ctrl-C, a full disk), as the tests of the files written whole use it."""

from pathlib import Path

from wingwatch.results import partial_file


def cut_text_writes(monkeypatch, name: str, stop: BaseException | type[BaseException] = KeyboardInterrupt
                    ) -> list[Path]:
    """Make ``Path.write_text`` of the file named ``name``, under that name or its partial one
    (:func:`~wingwatch.results.partial_file`), write the first half of its text and then raise ``stop``.

    Written in place, the file is left truncated under its own name (an older one lost); written through
    :func:`~wingwatch.results.completed_file`, it is left nowhere. Returns the paths cut short, as they come.
    """
    write_text = Path.write_text
    cut: list[Path] = []

    def half_then_stop(path, data, *args, **kwargs):
        if path.name not in (name, partial_file(name).name):
            return write_text(path, data, *args, **kwargs)
        write_text(path, data[:len(data) // 2], *args, **kwargs)
        cut.append(path)
        raise stop

    monkeypatch.setattr(Path, "write_text", half_then_stop)
    return cut
