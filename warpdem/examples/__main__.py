"""python -m warpdem.examples NAME [ARGS]: run one example.

python -m warpdem.examples demo [--device cpu] [--beads 4000] [--turns 1]
python -m warpdem.examples contact_model [--E 1.5e9] [--e 0.6]
"""

from __future__ import annotations

import argparse
import sys

from warpdem.examples import contact_model, demo


def _demo(argv) -> int:
    ap = argparse.ArgumentParser(prog="python -m warpdem.examples demo", description=demo.__doc__.split("\n\n")[0])
    ap.add_argument("--device", default=None, help="cpu or cuda:0 (default: warp's default device)")
    ap.add_argument("--beads", type=int, default=4000)
    ap.add_argument("--turns", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=1.0, help="turns per second")
    ap.add_argument("--settle", type=float, default=0.15, help="settling time [s]")
    a = ap.parse_args(argv)
    demo.run_demo(device=a.device, beads=a.beads, turns=a.turns, rate=a.rate, settle=a.settle)
    return 0


EXAMPLES = {"demo": _demo, "contact_model": contact_model.main}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in EXAMPLES:
        print(f"usage: python -m warpdem.examples NAME [ARGS], NAME one of: {', '.join(EXAMPLES)}", file=sys.stderr)
        return 2
    return EXAMPLES[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
