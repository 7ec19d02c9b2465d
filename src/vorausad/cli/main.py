"""Entry point of the ``vorausad`` command. Subcommands live in sibling modules."""

from __future__ import annotations

import click

from vorausad import __version__
from vorausad.cli._common import OneLineErrorGroup


@click.group(cls=OneLineErrorGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vorausad")
def cli() -> None:
    """Anomaly detection on industrial robot machine data (voraus-AD)."""
    from vorausad.cli._common import one_line_warnings

    one_line_warnings()


def _register() -> None:
    from vorausad.cli import data as data_cmd

    cli.add_command(data_cmd.data)

    from vorausad.cli.simulate import simulate as simulate_cmd

    cli.add_command(simulate_cmd)

    from vorausad.cli import report as report_cmd

    cli.add_command(report_cmd.report)

    from vorausad.cli import models as models_cmd

    for command in models_cmd.COMMANDS:
        cli.add_command(command)

    from vorausad.cli.explain import explain as explain_cmd

    cli.add_command(explain_cmd)

    from vorausad.cli import deploy as deploy_cmd

    for command in deploy_cmd.COMMANDS:
        cli.add_command(command)


_register()


def main() -> None:
    cli()


if __name__ == "__main__":
    main()
