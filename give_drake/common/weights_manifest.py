"""Weight files are checked against a manifest before they are loaded.

Every folder that holds weight files keeps a ``weights_manifest.json`` beside
them, written by the command that trains them (``train_hand`` through
``hand_net.save_weights``, ``train`` for the flow policy)::

    {"format": 1, "files": {"hand_net.pt": {"sha256": "<64 hex>", "bytes": 2712345}}}

``check_weights(path)`` compares the file's size and SHA-256 with its entry
before any byte of it reaches the deserialiser, so a truncated, garbled or
replaced file is refused with one line that names the file and says what to do
(restore the shipped file from git or retrain with ``retrain``, the command the
caller names), instead of loading silently or failing deep inside torch.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from give_drake.common.records import write_text_atomic

MANIFEST_NAME = "weights_manifest.json"
MANIFEST_FORMAT = 1
RETRAIN = "the command that trained it"


class WeightsFileError(ValueError):
    """A weight file is missing, unreadable or does not match its manifest."""


def manifest_path(weights: Path) -> Path:
    return Path(weights).parent / MANIFEST_NAME


def file_digest(path: Path) -> dict:
    """{"sha256": hex digest, "bytes": size} of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"sha256": digest.hexdigest(), "bytes": Path(path).stat().st_size}


def _what_to_do(weights: Path, retrain: str) -> str:
    from give_drake.common.paths import REPO_ROOT

    try:
        shown = weights.resolve().relative_to(REPO_ROOT)
    except ValueError:
        return f"replace it with weights written by `{retrain}`"
    return f"restore it with `git checkout -- {shown} {shown.parent / MANIFEST_NAME}` or retrain with `{retrain}`"


def read_manifest(manifest: Path, retrain: str = RETRAIN) -> dict:
    """The ``files`` table of a manifest (WeightsFileError if unreadable)."""
    try:
        data = json.loads(Path(manifest).read_text())
        files = data["files"]
        if data.get("format") != MANIFEST_FORMAT or not isinstance(files, dict):
            raise ValueError
    except FileNotFoundError:
        raise WeightsFileError(f"{manifest}: weights manifest not found") from None
    except (OSError, ValueError, KeyError, TypeError):
        raise WeightsFileError(f"{manifest}: not a readable weights manifest (format "
                               f"{MANIFEST_FORMAT}, written by `{retrain}`)") from None
    return files


def record_weights(weights: Path) -> Path:
    """Add or replace ``weights``' entry in the manifest beside it (atomic write)."""
    weights = Path(weights)
    manifest = manifest_path(weights)
    files = read_manifest(manifest) if manifest.is_file() else {}
    files[weights.name] = file_digest(weights)
    write_text_atomic(manifest, json.dumps({"format": MANIFEST_FORMAT,
                                            "files": dict(sorted(files.items()))}, indent=2) + "\n")
    return manifest


def check_weights(weights: Path, retrain: str = RETRAIN) -> None:
    """Raise WeightsFileError unless ``weights`` matches its manifest entry; the message
    names ``retrain``, the command that writes the file."""
    weights = Path(weights)
    if not weights.is_file():
        raise WeightsFileError(f"{weights}: weights file not found ({_what_to_do(weights, retrain)})")
    manifest = manifest_path(weights)
    if not manifest.is_file():
        raise WeightsFileError(f"{weights}: no {MANIFEST_NAME} beside it to check the file "
                               f"against; {_what_to_do(weights, retrain)} (training writes both)")
    entry = read_manifest(manifest, retrain).get(weights.name)
    if not isinstance(entry, dict) or not {"sha256", "bytes"} <= set(entry):
        raise WeightsFileError(f"{weights}: not listed in {manifest}; {_what_to_do(weights, retrain)}")
    try:
        found = file_digest(weights)
    except OSError as e:
        raise WeightsFileError(f"{weights}: cannot read it ({e.strerror}); "
                               f"{_what_to_do(weights, retrain)}") from None
    if found["bytes"] != entry["bytes"]:
        raise WeightsFileError(f"{weights}: {found['bytes']} bytes, but {manifest.name} lists "
                               f"{entry['bytes']} (truncated or replaced); {_what_to_do(weights, retrain)}")
    if found["sha256"] != entry["sha256"]:
        raise WeightsFileError(f"{weights}: SHA-256 differs from {manifest.name} (corrupted or "
                               f"replaced); {_what_to_do(weights, retrain)}")
