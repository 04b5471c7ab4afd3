"""The fix-links trial: the paper campaign's own runs again with the links for a fix set.

Section 6 of docs/model.md asks whether a fix should count only over a link that works both ways
(``RunConfig.fix_links = "two_way"``: the reference, beacon or neighbour, also confirms hearing
the robot), on the strength of "an unbroken communication link" and "the root cause of failure
occurs when sensing range drops below 2m". It would make sensor-faulty robots lose their fix as
the paper reports, but might cost more blocks than "sensor degradation [...] has the least
impact on performance" allows. This trial reruns the named experiments on the stored configs
(the same seeds, so each run is paired with its stored run) with ``fix_links`` set, and
prints each run's figures beside the stored run's, and the means of both per experiment.

    python -m twin.experiments.fix_links_trial \
        --experiments ideal:0:0 sensor:5:0 sensor:5:1 combined:0:0 combined:0:1 --seeds 10

The trial was run on the one-way runs of model version 8; the reading was taken into the model
as version 9 (two-way is the default since), so on today's stored runs ``--fix-links one_way``
is the comparison and the default, ``two_way``, reruns each stored run bit for bit.

Nothing is stored; the campaign's results are untouched (a reading taken into the model is a
model version of its own, with the campaign rerun).
"""

from __future__ import annotations

import argparse

from twin.experiments import option_trial


def main(argv: list[str] | None = None) -> int:
    """``option_trial`` with ``--set fix_links=VALUE`` (``--fix-links``, default two_way)."""
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--fix-links", default="two_way", choices=["one_way", "two_way"])
    args, rest = ap.parse_known_args(argv)
    prog = "python -m twin.experiments.fix_links_trial"
    return option_trial.main([*rest, "--set", f"fix_links={args.fix_links}"], prog=prog)


if __name__ == "__main__":
    raise SystemExit(main())
