"""The decoder's built-in parameters: the tuned optimum on the shipped policies' traces.

`defaults.json` beside this module holds the parameters and how they were obtained (the tuning run's
summary: traces, their provenance, evaluations, seed). `bash benchmarks/evaluate_decoder.sh` with
UPDATE_DEFAULTS=1 re-tunes and rewrites it through `python -m vkbd.decode.defaults BEST_JSON`, so the
defaults follow retrained policies with one command.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

DEFAULTS_PATH = Path(__file__).resolve().parent / "defaults.json"


def load_defaults() -> dict:
    """The parameter values of defaults.json (a plain mapping; DecoderParams validates them)."""
    return dict(json.loads(DEFAULTS_PATH.read_text(encoding="utf-8"))["params"])


OOV_NOTE = ("not the tuned value: ln of the default language model's out-of-vocabulary token rate (its "
            "meta.json oov_rate); tuning phrases without names only show the cost of garbage literals")


def calibrated_oov_logprob() -> float:
    """ln of the default language model's out-of-vocabulary token rate (docs/decoder.md)."""
    import math

    from vkbd.files import read_json
    from vkbd.lm.build import default_lm_dir

    return round(math.log(read_json(default_lm_dir() / "meta.json", "language-model metadata")["oov_rate"]), 2)


def _without_machine_paths(value):
    """The record with absolute paths cut to file names: it is committed, machines differ."""
    if isinstance(value, dict):
        return {k: _without_machine_paths(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_without_machine_paths(v) for v in value]
    if isinstance(value, str) and value.startswith("/"):
        return Path(value).name
    return value


def write_defaults(best_json: str | Path, note: str = "") -> dict:
    """Make a `vkbd tune decoder` best.json the built-in defaults (validated, temp file then rename)."""
    from vkbd.decode.decoder import DecoderParams
    from vkbd.files import atomic_write, read_json

    best = read_json(best_json, "tuning summary")
    tuned = DecoderParams.load(best_json).model_dump()
    params = dict(tuned, oov_logprob=calibrated_oov_logprob())
    record = dict(params=params, tuned_params=tuned, oov_logprob_calibrated=OOV_NOTE,
                  obtained_by="vkbd tune decoder (benchmarks/evaluate_decoder.sh)" + note,
                  cer_corr_on_tuning_traces=best.get("cer_corr"), evaluations=best.get("evaluations"),
                  seed=best.get("seed"), domain=best.get("domain", "paper"),
                  made_from=_without_machine_paths(best.get("made_from")),
                  eval=_without_machine_paths(best.get("eval")))
    with atomic_write(DEFAULTS_PATH) as fh:
        fh.write(json.dumps(record, indent=2) + "\n")
    return params


if __name__ == "__main__":
    print(write_defaults(sys.argv[1], "".join(f"; {a}" for a in sys.argv[2:])))
