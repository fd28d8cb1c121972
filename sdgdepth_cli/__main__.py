"""Allow ``python -m sdgdepth_cli`` as a synonym of the ``sdgdepth`` command."""

from sdgdepth_cli.cli.main import main

main()
