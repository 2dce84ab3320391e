"""The ``greenloc`` command line: parses, calls, prints."""

from __future__ import annotations

import sys

import click

from greenloc import __version__
from greenloc.errors import GreenlocError


class _Group(click.Group):
    """Turns :class:`GreenlocError` into a one-line message and exit code 2."""

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except GreenlocError as exc:
            click.echo(f"greenloc: error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="greenloc")
def main() -> None:
    """Energy-aware adaptive indoor localisation (HMM + reinforcement-learning controller)."""
