"""Both console entry points build their parsers and answer --help without error."""
import pytest

import rockrotate.cli
import twin.cli


@pytest.mark.parametrize("module", [rockrotate.cli, twin.cli])
def test_help_exits_cleanly(module, capsys):
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0
    assert "usage" in capsys.readouterr().out


@pytest.mark.parametrize("module", [rockrotate.cli, twin.cli])
def test_unknown_command_is_a_usage_error(module):
    with pytest.raises(SystemExit) as stop:
        module.main(["no-such-command"])
    assert stop.value.code == 2
