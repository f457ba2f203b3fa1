"""`python -m pshev_dsl` runs the `pshev` command."""
import sys

from pshev_dsl.cli import main

sys.exit(main())
