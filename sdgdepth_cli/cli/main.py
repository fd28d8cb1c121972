"""The ``sdgdepth`` command group; each subcommand lives in its own module."""

from __future__ import annotations

import click

from sdgdepth_cli import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sdgdepth")
def main() -> None:
    """Dense metric depth from rectified stereo and sparse LiDAR (SDG-Depth)."""


from sdgdepth_cli.cli.prepare import prepare  # noqa: E402

main.add_command(prepare)

from sdgdepth_cli.cli.score import score  # noqa: E402  (subcommand modules import their work lazily)

main.add_command(score)

from sdgdepth_cli.cli.synth import synth  # noqa: E402

main.add_command(synth)

from sdgdepth_cli.cli.infer import infer  # noqa: E402
from sdgdepth_cli.cli.convert import convert  # noqa: E402

main.add_command(infer)
main.add_command(convert)

from sdgdepth_cli.cli.train import train  # noqa: E402

main.add_command(train)
