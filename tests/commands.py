"""What the tests of bad input share: a command run in-process that must fail in one line."""

from __future__ import annotations

from ribbonplan.cli import main


def one_error(capsys, *argv: object) -> str:
    """Run the command line in-process: exit 1 and exactly one line on stderr, no traceback;
    the line."""
    code = main([str(arg) for arg in argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 1, err
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]
