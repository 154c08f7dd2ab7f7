"""`python -m vkbd.decode.update_defaults BEST_JSON [NOTE ...]`: make a tuning run's optimum the decoder's
built-in defaults (vkbd/decode/defaults.json), with the record of how it was obtained."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from vkbd.decode.decoder import DecoderParams
from vkbd.decode.defaults import DEFAULTS_PATH, OOV_NOTE, _without_machine_paths, calibrated_oov_logprob
from vkbd.files import atomic_write, read_json


def write_defaults(best_json: str | Path, note: str = "") -> dict:
    """Make a `vkbd tune decoder` best.json the built-in defaults (validated, temp file then rename)."""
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
