"""Training checkpoints on disk: tensors and plain data only, read without running code.

A checkpoint is one ``torch.save`` file holding a dict of tensors and plain data:
numbers, booleans, strings, None, lists, tuples and dicts of them (weights, the
optimizer's state, the resolved config, the split, counters). Checkpoints are shared
between people, and a pickle can name any Python callable to run while it loads, so
:func:`load_checkpoint` reads with ``torch.load(weights_only=True)``, whose unpickler
builds tensors and those plain types and refuses any other name in the file before
anything in it runs. :func:`save_checkpoint` checks that what it writes is of that kind,
so every checkpoint pourgen writes loads that way.

Checkpoints of older pourgen versions, which kept torch's version as a ``TorchVersion``
(a string), load as they are. One that holds other objects (numpy scalars, paths) is
refused with what to do: convert it once, if it is trusted, with
``python -m train.checkpoint upgrade OLD.pt NEW.pt`` (:func:`upgrade_checkpoint`, the
one place that unpickles in full, and only on that request).
"""

from __future__ import annotations

import io
import pickle
import re
import sys
from pathlib import Path
from typing import Any

import torch
from torch.torch_version import TorchVersion

from pourgen.errors import UserError
from pourgen.records import atomic_write_bytes
from train.config import build_network, config_from_dict

CHECKPOINT_FORMAT = 1
_PLAIN = (bool, int, float, str, type(None))
# Older checkpoints carry torch.__version__ as it is, a TorchVersion: a str subclass that the
# unpickler builds from its string alone (read back as str).
_OLDER_PLAIN = [TorchVersion]


def plain_data_problem(obj: Any, where: str = "checkpoint") -> str | None:
    """Where ``obj`` holds something other than tensors and plain data (e.g.
    ``"checkpoint['pos_weight'] is a numpy.float64"``), or None when it holds only those."""
    if type(obj) in (torch.Tensor, torch.nn.Parameter) or type(obj) in _PLAIN:  # (numpy.float64: no)
        return None
    if type(obj) in (list, tuple):
        return next((p for i, v in enumerate(obj) if (p := plain_data_problem(v, f"{where}[{i}]"))), None)
    if isinstance(obj, dict) and type(obj).__module__ in ("builtins", "collections"):  # (OrderedDict)
        for k, v in obj.items():
            if type(k) not in (str, int):
                return f"{where} has a key of type {type(k).__module__}.{type(k).__qualname__}"
            if problem := plain_data_problem(v, f"{where}[{k!r}]"):
                return problem
        return None
    return f"{where} is a {type(obj).__module__}.{type(obj).__qualname__}"


def save_checkpoint(path: Path, ckpt: dict[str, Any]) -> None:
    """Write a checkpoint whole or not at all (fsynced, renamed): a crash or a full disk
    leaves the previous ``last.pt`` readable for resuming. A value other than tensors and
    plain data is a bug of the caller (TypeError), found here rather than by a reader."""
    problem = plain_data_problem(ckpt)
    if problem:
        raise TypeError(f"a checkpoint holds tensors and plain data only: {problem}")
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_checkpoint(path: Path) -> dict[str, Any]:
    """The checkpoint at ``path``, read as data only; a UserError for a missing, corrupt
    or foreign file, and for one whose pickle names objects beyond tensors and plain data
    (refused before anything in it runs)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"checkpoint not found: {path}")
    try:
        with torch.serialization.safe_globals(_OLDER_PLAIN):
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "weights only" not in str(exc).lower():
            raise UserError(f"cannot read checkpoint {path}: {exc}") from None
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        raise UserError(
            f"refusing checkpoint {path}: it holds Python objects beyond tensors and plain data "
            f"({found.group(1) if found else 'an object'}), which loading could run as code; if it is "
            f"a checkpoint of an older pourgen that you trust, convert it once with "
            f"`python -m train.checkpoint upgrade {path} NEW.pt`, else train again") from None
    except Exception as exc:  # a truncated or foreign file
        raise UserError(f"cannot read checkpoint {path}: {exc}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"{path} is not a pourgen training checkpoint")
    if "torch" in ckpt:
        ckpt["torch"] = str(ckpt["torch"])
    return ckpt


def model_from_checkpoint(ckpt: dict[str, Any]) -> torch.nn.Module:
    """The network stored in a loaded checkpoint, weights restored, in eval mode."""
    model = build_network(ckpt["model"], ckpt["task"], config_from_dict(ckpt["config"]))
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()


def _to_plain(obj: Any) -> Any:
    """``obj`` with numpy values as numbers or tensors, paths as strings, containers walked."""
    import numpy as np

    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return (tuple if isinstance(obj, tuple) else list)(_to_plain(v) for v in obj)
    return obj


def upgrade_checkpoint(src: Path, dst: Path) -> Path:
    """Rewrite the trusted older checkpoint ``src`` as tensors and plain data at ``dst``.

    This unpickles ``src`` in full (it can run code the file names): only for a file
    whose origin you trust, such as one an older pourgen wrote on your own machine.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise UserError(f"checkpoint not found: {src}")
    try:
        ckpt = torch.load(src, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise UserError(f"cannot read checkpoint {src}: {exc}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"{src} is not a pourgen training checkpoint")
    ckpt = _to_plain(ckpt)
    problem = plain_data_problem(ckpt)
    if problem:
        raise UserError(f"cannot upgrade {src}: {problem}, which is not tensors or plain data")
    save_checkpoint(dst, ckpt)
    return dst


def main(argv: list[str] | None = None) -> None:
    """``python -m train.checkpoint upgrade OLD.pt NEW.pt``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3 or args[0] != "upgrade":
        print("usage: python -m train.checkpoint upgrade OLD.pt NEW.pt  (OLD.pt is unpickled in full: "
              "only a file you trust)", file=sys.stderr)
        sys.exit(2)
    try:
        print(f"wrote {upgrade_checkpoint(Path(args[1]), Path(args[2]))}")
    except UserError as exc:
        print(f"pourgen: error: {' '.join(str(exc).split())}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
