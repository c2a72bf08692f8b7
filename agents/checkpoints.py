"""Where a run's files live, committing a model with its statistics atomically, and loading them with
clear errors.

A run folder (``train.py --out DIR``) holds::

    run_config.json            task, env id and kwargs, hyperparameters, seeds, sessions, versions
    model.zip                  the latest model (end of training, Ctrl-C / SIGTERM, or a crash)
    vecnormalize.pkl           its VecNormalize statistics
    replay_buffer.pkl          SAC / TD3 only: the replay buffer, so that --resume goes on learning from it
    checkpoint.json            the manifest that commits them together (see below)
    best/best_model.zip        the best model of the periodic evaluations ...
    best/vecnormalize.pkl      ... and the statistics it was evaluated with (best/checkpoint.json)
    checkpoints/<algo>_<N>_steps.zip, <algo>_vecnormalize_<N>_steps.pkl, [<algo>_replay_buffer_<N>_steps.pkl,]
                               <algo>_<N>_steps.json (algo: ppo, sac or td3)
    logs/run_<k>/              one folder per training session (k = 0, 1, ... on resume):
                               progress.csv (SB3 logger), monitor/<rank>.monitor.csv, eval/evaluations.npz

**Atomic commits** (:func:`commit_checkpoint`). A model and its statistics are written as new files with
unique names in the folder's ``.checkpoint-data/`` (each flushed and fsynced), then the manifest is
written to a temporary file, fsynced and renamed over the old one: that rename is the commit. The
manifest records both files' names, sizes and SHA-256 and the step count. Only then are the familiar
names (``model.zip``, ``vecnormalize.pkl``) pointed at the new files (hard links, or copies where the
file system has none; the data is not stored twice) and the previous commit's files removed. A crash at
any moment therefore leaves the previous commit or the new one intact, and :func:`verify_checkpoint`
finds it: it accepts a file only if its size and SHA-256 match the manifest, falling back from the
familiar name to the committed data file. Every commit runs inside :func:`agents.stopping.critical`, so
SIGINT / SIGTERM cannot interrupt it. Folders written before manifests existed (such as
``agents/pretrained/``) have none: they load as before, with a warning where it matters (``--resume``).

Security: an SB3 ``.zip`` and a VecNormalize ``.pkl`` are unpickled when loaded, and unpickling can run
arbitrary code. Only load files you (or someone you trust) produced.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import pickle
import re
import secrets
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

__all__ = [
    "CHECKPOINT_FORMAT",
    "MANIFEST",
    "RUN_CONFIG",
    "Checkpoint",
    "InconsistentCheckpointError",
    "ModelFiles",
    "atomic_write_bytes",
    "clear_checkpoints",
    "commit_checkpoint",
    "find_run_dir",
    "load_model",
    "load_run_config",
    "load_vec_normalize",
    "manifest_path",
    "resolve_checkpoint",
    "resolve_model_files",
    "verify_checkpoint",
]

RUN_CONFIG = "run_config.json"
MODEL = "model.zip"
BEST_MODEL = "best_model.zip"
VEC_NORMALIZE = "vecnormalize.pkl"
REPLAY_BUFFER = "replay_buffer.pkl"
MANIFEST = "checkpoint.json"
#: Folder (inside the folder of a checkpoint) holding the committed files under unique names.
DATA_DIR = ".checkpoint-data"
#: The ``format`` of a manifest; ``run_config.json`` records it as ``checkpoint_format`` (runs that have
#: it must have manifests: a missing one means an interrupted first save, not an old run).
CHECKPOINT_FORMAT = 1
_FORMAT_TAG = "piezotail-checkpoint/1"
_CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")
_CHECKPOINT_JSON = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.json$")
_CHECKPOINT_PKL = re.compile(r"^.+_(vecnormalize|replay_buffer)_\d+_steps\.pkl$")

#: Test seam: called with the phase of a commit that just completed ("model", "vec_normalize",
#: "manifest", "alias:<name>"), e.g. to simulate a crash there.
_COMMIT_HOOK: Callable[[str], None] | None = None


class InconsistentCheckpointError(ValueError):
    """A model and its statistics that are not the pair a manifest committed (or a corrupt manifest)."""


@dataclass(frozen=True)
class ModelFiles:
    """The files of one saved policy.

    :param model: the SB3 model zip.
    :param vec_normalize: its VecNormalize statistics (may not exist: checked when loaded).
    :param run_dir: the run folder holding ``run_config.json``, or None when there is none.
    """

    model: Path
    vec_normalize: Path
    run_dir: Path | None


@dataclass(frozen=True)
class Checkpoint:
    """A model and statistics file verified to belong together.

    :param model: the model zip to load (the familiar name, or the committed data file it should be).
    :param vec_normalize: its statistics.
    :param num_timesteps: the step count the manifest records (None without a manifest).
    :param manifest: the manifest, or None for a folder written before manifests (unverified).
    :param run_dir: the run folder holding ``run_config.json``, or None.
    :param replay_buffer: the committed replay buffer of an off-policy model, or None (none saved).
    """

    model: Path
    vec_normalize: Path
    num_timesteps: int | None
    manifest: Path | None
    run_dir: Path | None = None
    replay_buffer: Path | None = None


# ---------------------------------------------------------------------------- locating
def find_run_dir(path: str | Path, levels: int = 2) -> Path | None:
    """The nearest folder at or above ``path`` (at most ``levels`` up) holding ``run_config.json``.

    :param path: a file or folder inside a run folder.
    :param levels: how many parents to look through.
    :return: the run folder or None.
    """
    p = Path(path)
    p = p if p.is_dir() else p.parent
    for candidate in [p, *list(p.parents)[:levels]]:
        if (candidate / RUN_CONFIG).is_file():
            return candidate
    return None


def manifest_path(model: str | Path) -> Path:
    """The manifest that commits a model zip: ``checkpoint.json`` beside ``model.zip`` or
    ``best_model.zip``, ``<prefix>_<N>_steps.json`` beside a checkpoint, ``<stem>.json`` otherwise."""
    p = Path(model)
    if p.name in (MODEL, BEST_MODEL):
        return p.with_name(MANIFEST)
    m = _CHECKPOINT.match(p.name)
    if m:
        return p.with_name(f"{m['prefix']}_{m['steps']}_steps.json")
    return p.with_suffix(".json")


def resolve_model_files(path: str | Path) -> ModelFiles:
    """The model zip and statistics file that ``path`` names.

    :param path: a run folder (its ``model.zip``), a ``best/`` folder (``best_model.zip``), a checkpoint
        ``.../ppo_<N>_steps.zip`` (its ``ppo_vecnormalize_<N>_steps.pkl``) or any model zip (the
        ``vecnormalize.pkl`` beside it).
    :return: the files.
    :raises FileNotFoundError: when the path or the model zip in it does not exist.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no model at {p}: give a run folder, a best/ folder or a model .zip")
    if p.is_dir():
        for name in (MODEL, BEST_MODEL):
            if (p / name).is_file():
                return ModelFiles(p / name, p / VEC_NORMALIZE, find_run_dir(p))
        if (p / MANIFEST).is_file():  # committed, the familiar names not (yet) in place
            names = _manifest_names(p / MANIFEST)
            if names is not None:
                return ModelFiles(p / names[0], p / names[1], find_run_dir(p))
        raise FileNotFoundError(f"no {MODEL} or {BEST_MODEL} in {p} "
                                f"(checkpoints are in {p / 'checkpoints'})")  # fmt: skip
    m = _CHECKPOINT.match(p.name)
    if m:  # CheckpointCallback's naming
        stats = p.with_name(f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")
    else:
        stats = p.with_name(VEC_NORMALIZE)
    return ModelFiles(p, stats, find_run_dir(p))


def _manifest_names(path: Path) -> tuple[str, str] | None:
    try:
        data = json.loads(path.read_text())
        return str(data["model"]["name"]), str(data["vec_normalize"]["name"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


# ---------------------------------------------------------------------------- writing
def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _unique() -> str:
    return f"{os.getpid()}-{secrets.token_hex(4)}"


def _write_synced(path: Path, write: Callable[[IO[bytes]], Any]) -> None:
    with open(path, "xb") as fh:  # "x": never reuse an existing name
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically: a uniquely named temporary file in the same folder,
    flushed and fsynced, renamed over ``path`` (readers see the old or the new file, never a part).

    :param path: the file to write.
    :param data: its new content.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{_unique()}.tmp")
    try:
        _write_synced(tmp, lambda fh: fh.write(data))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _digest(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return path.stat().st_size, h.hexdigest()


def _hook(phase: str) -> None:
    if _COMMIT_HOOK is not None:
        _COMMIT_HOOK(phase)


def _point_name_at(data: Path, target: Path) -> None:
    """Make ``target`` the file ``data`` (a hard link, else a synced copy), atomically."""
    tmp = target.with_name(f".{target.name}.{_unique()}.tmp")
    try:
        try:
            os.link(data, tmp)
        except OSError:  # no hard links here (FAT, some network file systems)
            with open(data, "rb") as src:
                _write_synced(tmp, lambda fh: shutil.copyfileobj(src, fh))
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def commit_checkpoint(
    folder: str | Path,
    model,
    vec_normalize,
    *,
    model_name: str = MODEL,
    stats_name: str = VEC_NORMALIZE,
    manifest_name: str = MANIFEST,
    replay_name: str | None = None,
) -> Checkpoint:
    """Save ``model`` and its VecNormalize statistics in ``folder`` as one atomic commit (see the module
    docstring), with SIGINT / SIGTERM deferred until it is done.

    :param folder: the folder (created if needed).
    :param model: the SB3 model (its ``num_timesteps`` is recorded).
    :param vec_normalize: its VecNormalize wrapper (pickled without the wrapped env, as ``save`` does).
    :param model_name: the familiar name of the model zip.
    :param stats_name: the familiar name of the statistics.
    :param manifest_name: the manifest's name.
    :param replay_name: the familiar name of the replay buffer of an off-policy model, committed with
        the other two (None: not saved).
    :return: the committed checkpoint (its familiar names).
    """
    from agents import stopping

    folder = Path(folder)
    steps = int(model.num_timesteps)
    with stopping.critical():
        data_dir = folder / DATA_DIR
        data_dir.mkdir(parents=True, exist_ok=True)
        token = f"{steps}-{_unique()}"
        entries: dict[str, dict[str, Any]] = {}
        writers: list[tuple[str, str, Callable[[IO[bytes]], Any]]] = [
            ("model", model_name, model.save),
            ("vec_normalize", stats_name, lambda fh: pickle.dump(vec_normalize, fh)),
        ]
        if replay_name is not None:
            writers.append(("replay_buffer", replay_name, model.save_replay_buffer))
        try:
            for key, name, write in writers:
                data = data_dir / f"{name}.{token}"
                _write_synced(data, write)
                size, sha = _digest(data)
                entries[key] = {"name": name, "data": f"{DATA_DIR}/{data.name}", "size": size, "sha256": sha}
                _hook(key)
        except BaseException:  # nothing was committed: drop the partial files
            for _, name, _ in writers:
                (data_dir / f"{name}.{token}").unlink(missing_ok=True)
            raise
        _fsync_dir(data_dir)
        manifest = {"format": _FORMAT_TAG, "num_timesteps": steps,
                    "written_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                    **entries}  # fmt: skip
        atomic_write_bytes(folder / manifest_name, (json.dumps(manifest, indent=2) + "\n").encode())
        _hook("manifest")
        for entry in entries.values():  # the familiar names, after the commit
            _point_name_at(folder / entry["data"], folder / entry["name"])
            _hook(f"alias:{entry['name']}")
        _fsync_dir(folder)
        keep = {Path(e["data"]).name for e in entries.values()}
        for entry in entries.values():  # earlier commits of these names, and leftovers of crashed ones
            for old in data_dir.glob(f"{glob_escape(entry['name'])}.*"):
                if old.name not in keep:
                    old.unlink(missing_ok=True)
            for tmp in folder.glob(f".{glob_escape(entry['name'])}.*.tmp"):
                tmp.unlink(missing_ok=True)
    replay = None if replay_name is None else folder / replay_name
    return Checkpoint(folder / model_name, folder / stats_name, steps, folder / manifest_name,
                      find_run_dir(folder), replay)  # fmt: skip


def glob_escape(name: str) -> str:
    """``name`` with the glob metacharacters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def clear_checkpoints(run_dir: str | Path) -> None:
    """Remove the checkpoints a previous run left in ``run_dir`` (``--overwrite``): the latest model, the
    best one and the periodic ones, with their manifests and data. Other files are left alone.

    :param run_dir: the run folder.
    """
    run_dir = Path(run_dir)
    for folder, names in ((run_dir, (MODEL, VEC_NORMALIZE, REPLAY_BUFFER, MANIFEST)),
                          (run_dir / "best", (BEST_MODEL, VEC_NORMALIZE, MANIFEST))):  # fmt: skip
        for name in names:
            (folder / name).unlink(missing_ok=True)
        shutil.rmtree(folder / DATA_DIR, ignore_errors=True)
    ckpts = run_dir / "checkpoints"
    if ckpts.is_dir():
        for p in ckpts.iterdir():
            if p.is_file() and (_CHECKPOINT.match(p.name) or _CHECKPOINT_JSON.match(p.name)
                                or _CHECKPOINT_PKL.match(p.name)):  # fmt: skip
                p.unlink(missing_ok=True)
        shutil.rmtree(ckpts / DATA_DIR, ignore_errors=True)


# ---------------------------------------------------------------------------- verifying
def _read_manifest(path: Path) -> dict[str, Any] | None:
    ours = path.name == MANIFEST or _CHECKPOINT_JSON.match(path.name) is not None
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        if not ours:
            return None
        raise InconsistentCheckpointError(f"the checkpoint manifest {path} is corrupt ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != _FORMAT_TAG:
        if not ours:
            return None
        raise InconsistentCheckpointError(f"{path} is not a checkpoint manifest of train.py "
                                          f"(format {_FORMAT_TAG!r})")  # fmt: skip
    for key in ("model", "vec_normalize"):
        entry = data.get(key)
        if not (isinstance(entry, dict) and all(k in entry for k in ("name", "data", "size", "sha256"))):
            raise InconsistentCheckpointError(f"the checkpoint manifest {path} has no valid {key!r} entry")
    return data


def _match(path: Path, entry: dict[str, Any]) -> str | None:
    """None when ``path`` is the file ``entry`` committed, else why not."""
    if not path.is_file():
        return "missing"
    size, sha = _digest(path)
    if size != entry["size"]:
        return f"{size} bytes, the manifest says {entry['size']}"
    if sha != entry["sha256"]:
        return "its SHA-256 differs from the manifest's"
    return None


def verify_checkpoint(files: ModelFiles, require_manifest: bool | None = None) -> Checkpoint:
    """The consistent model and statistics pair that ``files`` name, checked against its manifest.

    :param files: from :func:`resolve_model_files`.
    :param require_manifest: refuse files without a manifest; None: when the run's ``run_config.json``
        records a ``checkpoint_format`` (the run was written with manifests).
    :return: the pair to load (the committed data files where a familiar name does not match).
    :raises InconsistentCheckpointError: when the files are not the committed pair, naming them.
    """
    manifest = manifest_path(files.model)
    data = _read_manifest(manifest)
    if data is None:
        if require_manifest is None:
            require_manifest = "checkpoint_format" in load_run_config(files.run_dir)
        if require_manifest:
            raise InconsistentCheckpointError(
                f"{files.model} has no manifest {manifest.name} although its run writes one: its save was "
                "interrupted, so it may not match its statistics; use another checkpoint"
            )
        return Checkpoint(files.model, files.vec_normalize, None, None, files.run_dir)
    chosen: dict[str, Path] = {}
    pairs = [("model", files.model), ("vec_normalize", files.vec_normalize)]
    replay = data.get("replay_buffer")
    if isinstance(replay, dict) and all(k in replay for k in ("name", "data", "size", "sha256")):
        pairs.append(("replay_buffer", manifest.parent / replay["name"]))
    for key, given in pairs:
        entry = data[key]
        folder = manifest.parent
        candidates = [given, folder / entry["name"], folder / entry["data"]]
        reasons = []
        for c in dict.fromkeys(candidates):
            why = _match(c, entry)
            if why is None:
                chosen[key] = c
                break
            reasons.append(f"{c.name}: {why}")
        else:
            raise InconsistentCheckpointError(
                f"{given} is not the file {manifest} committed ({'; '.join(reasons)}): the model and its "
                "statistics would not match; use another checkpoint (e.g. one in checkpoints/)"
            )
    return Checkpoint(chosen["model"], chosen["vec_normalize"], int(data.get("num_timesteps", -1)), manifest,
                      files.run_dir, chosen.get("replay_buffer"))  # fmt: skip


def resolve_checkpoint(path: str | Path) -> Checkpoint:
    """:func:`resolve_model_files` then :func:`verify_checkpoint`.

    :param path: a run folder, a ``best/`` folder or a model zip.
    :return: the verified pair.
    :raises FileNotFoundError: when there is no model there.
    :raises InconsistentCheckpointError: when the model and statistics are not a committed pair.
    """
    return verify_checkpoint(resolve_model_files(path))


# ---------------------------------------------------------------------------- loading
def load_run_config(run_dir: str | Path | None) -> dict[str, Any]:
    """The ``run_config.json`` of a run folder ({} for None).

    :param run_dir: the run folder.
    :return: the configuration.
    :raises ValueError: when the file is not valid JSON.
    """
    if run_dir is None:
        return {}
    path = Path(run_dir) / RUN_CONFIG
    if not path.is_file():
        return {}
    try:
        cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}); fix or remove it") from exc
    if not isinstance(cfg, dict):
        raise ValueError(f"{path} does not hold a JSON object; fix or remove it")
    return cfg


def load_model(path: str | Path, env=None, device: str = "cpu", algo: str | None = None, **kwargs):
    """Load an SB3 model zip of any algorithm of :data:`agents.algorithms.ALGORITHMS` (this unpickles
    it: trusted files only).

    :param path: the ``.zip`` file.
    :param env: the (VecNormalize-wrapped) env to attach, or None.
    :param device: torch device.
    :param algo: the algorithm that wrote it; None reads it from the zip
        (:func:`agents.algorithms.detect_algorithm`).
    :param kwargs: attributes to change when loading (SB3's ``load`` keyword arguments).
    :return: the model.
    :raises FileNotFoundError: when the file does not exist.
    :raises ValueError: when it is not a loadable SB3 zip of a known algorithm, naming the path.
    """
    from agents.algorithms import ALGORITHMS, algorithm_class, detect_algorithm

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model file {p} does not exist")
    found = detect_algorithm(p)
    if algo is None:
        algo = found
        if algo is None:
            raise ValueError(f"cannot load the SB3 model {p}: it is not an SB3 model zip of "
                             f"{'/'.join(ALGORITHMS)} (no readable 'data' entry naming one). "
                             "Is it a complete .zip written by train.py?")  # fmt: skip
    elif found is not None and found != algo:
        raise ValueError(f"{p} holds a {found.upper()} model, not {algo.upper()}")
    try:
        return algorithm_class(algo).load(str(p), env=env, device=device, **kwargs)
    except Exception as exc:  # a corrupt zip raises any of BadZipFile, KeyError, pickle/torch errors, ...
        raise ValueError(f"cannot load the SB3 model {p}: {type(exc).__name__}: {exc}. "
                         f"Is it a complete {algo.upper()} .zip written by train.py?") from exc  # fmt: skip


def load_vec_normalize(path: str | Path, venv):
    """Load VecNormalize statistics onto ``venv`` (this unpickles them: trusted files only).

    :param path: the ``.pkl`` file.
    :param venv: the VecEnv to wrap (its spaces must match the saved ones).
    :return: the VecNormalize wrapper.
    :raises FileNotFoundError: when the file does not exist.
    :raises ValueError: when it is not a VecNormalize pickle matching ``venv``, naming the path.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"VecNormalize statistics {p} do not exist; a model trained with "
                                "normalised observations is unusable without them")  # fmt: skip
    try:
        vn = VecNormalize.load(str(p), venv)
    except Exception as exc:  # corrupt pickle or mismatching spaces
        raise ValueError(f"cannot load the VecNormalize statistics {p}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"{p} holds a {type(vn).__name__}, not VecNormalize statistics")
    return vn
