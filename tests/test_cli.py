from typer.testing import CliRunner

import gsv
from gsv.cli import app


def test_cli_commands():
    runner = CliRunner()
    out = runner.invoke(app, ["version"])
    assert out.exit_code == 0 and gsv.__version__ in out.stdout
    out = runner.invoke(app, ["types"])
    assert out.exit_code == 0 and "Transform" in out.stdout and "Traversability" in out.stdout
    out = runner.invoke(app, ["conventions"])
    assert out.exit_code == 0 and "R_A_B" in out.stdout
