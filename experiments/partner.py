"""Shared control for the bimanual peg transfer (the paper's second experiment, Fig. 4).

    python experiments/partner.py configs/partner.yaml [--set episodes=20 ...]

The protocol is :func:`fuzzyjax.partner.protocol.run_partner`: demonstrations by operators A
and B, IT2 PFMBL partner models (and the type-1 polynomial and T-S baselines), the closed loop
with the unseen operator C, and the same episodes with C driving both hands alone. Writes
``summary.json``, ``fig4ab_demonstration.png``, ``fig4cd_closed_loop.png`` and
``episodes.rrd`` to ``output``. Same as ``fuzzyjax partner CONFIG``.
"""

import sys

from fuzzyjax.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["partner", *sys.argv[1:]]))
