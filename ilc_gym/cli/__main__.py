"""``python -m ilc_gym.cli``: the ``ilc-gym`` console script."""

from ilc_gym.cli import main

raise SystemExit(main())
