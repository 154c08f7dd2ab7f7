"""What runs on a dask worker: simulate one shard (grid point x slice of phrases), optionally decode.

Tasks carry plain data only (layout dict, phrases, policy bytes), so a worker on another machine needs
no shared file system. Each worker process materialises a policy once (keyed by its sha256) and loads the
language models and lexicon once; later tasks on that worker reuse them.
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from vkbd.files import sha256_of
from vkbd.metrics import cer
from vkbd.policy.io import METADATA, WEIGHTS


@dataclass(frozen=True)
class PolicyBlob:
    """A policy directory's two files as bytes; `sha256` is that of the weights (as in metadata.json)."""

    sha256: str
    metadata: bytes
    weights: bytes

    @classmethod
    def read(cls, directory: str | Path) -> "PolicyBlob":
        d = Path(directory)
        return cls(sha256=sha256_of(d / WEIGHTS), metadata=(d / METADATA).read_bytes(),
                   weights=(d / WEIGHTS).read_bytes())


@dataclass(frozen=True)
class ShardTask:
    """One unit of work. `seed` depends on the shard only, so every grid point sees the same motor-noise
    streams for the same phrases (common random numbers: differences between points are the design's)."""

    task_id: str
    point: int
    shard: int
    layout: dict  # Layout.model_dump() of the variant
    phrase_ids: tuple[int, ...]
    phrases: tuple[str, ...]
    condition: str
    hands: int
    repeats: int
    seed: int
    policy: PolicyBlob
    decoder_params: dict | None = None  # DecoderParams.model_dump(); None: no decoding


_POLICY_DIRS: dict[str, Path] = {}
_DECODER_PARTS: dict[tuple, tuple] = {}


def materialize_policy(blob: PolicyBlob) -> Path:
    """Write the policy to this machine's temp dir once per process (atomic rename; sha256 verified).
    The copy is named by weights and metadata together: the same weights may come with other behaviour
    (a policy re-exported under a newer task record), and a copy left by an earlier sweep is reused only
    when both files match."""
    key = hashlib.sha256(blob.sha256.encode() + hashlib.sha256(blob.metadata).digest()).hexdigest()
    cached = _POLICY_DIRS.get(key)
    if cached is not None and (cached / WEIGHTS).is_file():
        return cached
    if hashlib.sha256(blob.weights).hexdigest() != blob.sha256:
        raise RuntimeError("policy bytes do not match their sha256 (damaged in transfer)")
    final = Path(tempfile.gettempdir()) / f"vkbd-sweep-policy-{key[:16]}"
    if (not (final / WEIGHTS).is_file() or sha256_of(final / WEIGHTS) != blob.sha256
            or not (final / METADATA).is_file() or (final / METADATA).read_bytes() != blob.metadata):
        tmp = Path(tempfile.mkdtemp(prefix=".vkbd-policy-", dir=final.parent))
        (tmp / METADATA).write_bytes(blob.metadata)
        (tmp / WEIGHTS).write_bytes(blob.weights)
        try:
            os.replace(tmp, final)  # another process may have won the race: then use its copy
        except OSError:
            for f in tmp.iterdir():
                f.unlink()
            tmp.rmdir()
    _POLICY_DIRS[key] = final
    return final


def _decoder(layout, params: dict):
    """Decoder for this variant's key map; LMs and lexicon are loaded once per process and reused."""
    from vkbd.decode.decoder import Decoder, DecoderParams
    from vkbd.decode.keymap import KeyMap
    from vkbd.decode.lexicon import cached_lexicon
    from vkbd.lm.build import load_lms

    keymap = KeyMap.from_layout(layout)
    key = tuple(keymap.letter_labels)
    if key not in _DECODER_PARTS:
        lms = load_lms(None)
        _DECODER_PARTS[key] = (lms, cached_lexicon(lms, keymap.letter_labels))
    lms, lexicon = _DECODER_PARTS[key]
    return Decoder(keymap, lms, lexicon), DecoderParams.parse(params)


def run_shard(task: ShardTask) -> dict:
    """Simulate the shard's phrases on its variant; per-phrase rows with WPM, CER, IKI (and CER_corr)."""
    import numpy as np

    from vkbd.layout.schema import Layout
    from vkbd.simulate.engine import SimConfig, simulate

    t0 = time.monotonic()
    layout = Layout.model_validate(task.layout)
    policy_dir = materialize_policy(task.policy)
    cfg = SimConfig(condition=task.condition, hands=task.hands, repeats=task.repeats, seed=task.seed, workers=1)
    touches, table = simulate(layout, list(task.phrases), policy_dir, cfg)
    decoder = _decoder(layout, task.decoder_params) if task.decoder_params is not None else None
    by_phrase = dict(iter(touches.groupby(["phrase_id", "repeat"]))) if decoder else {}
    rows = []
    for r in table.itertuples(index=False):
        row = dict(phrase_id=task.phrase_ids[int(r.phrase_id)], repeat=int(r.repeat), stimulus=r.stimulus,
                   typed=r.typed, n_touches=int(r.n_touches), wpm=_num(r.wpm), cer=_num(r.cer),
                   iki_ms=_num(r.iki_ms))
        if decoder is not None:
            dec, params = decoder
            g = by_phrase.get((int(r.phrase_id), int(r.repeat)))
            if g is None or g.empty:
                text = ""  # nothing registered: nothing to decode
            else:
                ph = dec.prepare((int(r.phrase_id), int(r.repeat)), r.stimulus, g[["x_m", "y_m"]].to_numpy(np.float64))
                text = dec.decode_prepared(ph, params)
            row.update(decoded=text, cer_corr=cer(r.stimulus, text))
        rows.append(row)
    return dict(task=task.task_id, point=task.point, shard=task.shard, rows=rows,
                worker=f"{socket.gethostname()}:{os.getpid()}", pid=os.getpid(),
                elapsed_s=round(time.monotonic() - t0, 3))


def _num(v) -> float | None:
    """JSON has no NaN: undefined metrics (WPM of a one-touch phrase) travel as None."""
    v = float(v)
    return v if v == v and abs(v) != float("inf") else None
