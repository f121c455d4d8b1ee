"""Study files: a TOML file that changes the model, the task, the objective and the solver.

A study file has these sections, all optional (anything left out keeps the paper's
default, ``data/default_*.toml``)::

    [meta]                  description = "...", name = "..."   (free text)
    [model.knee...]         any knee parameter         e.g. [model.knee.condyle] a = { value = 3.1, unit = "cm" }
    [model.ligaments...]    transition_strain, frames, bundles.<name>.<field>
    [model.ligaments.ACL]   per ligament, applied to every bundle of it (ACL, PCL, MCL, LCL):
                              stiffness_scale = 1.5         multiplies each bundle's stiffness
                              stiffness = 2000              sets each bundle's stiffness (N/strain)
                              reference_strain = 0.03       sets each bundle's reference strain
                              remove = true                 removes the ligament's bundles
    [model.muscles]         strength_scale = 1.2            multiplies every muscle's F0
    [model.muscles.VAS]     strength_scale = 0.8            multiplies one muscle's F0 (with the above;
                                                            both apply on top of model.body.muscles.*.F0)
    [model.body...]         any body parameter         e.g. [model.body.muscles.VAS] F0 = 9000
    [model.body] subject    the person: subject = "scaled.osim" (an OpenSim model, relative to the
                            study file) or subject = { height = 1.7, mass = 65 } (kneeforce.model.subject);
                            a model file sets the segments, the heel and the pelvis scale (a study
                            that sets them too is refused); the muscles are scaled in both cases
    [task]                  duration; [task.initial], [task.final]: ankle_dorsiflexion, knee_flexion, hip_flexion
    [task.chair]            rising from a chair: height (m, the seat above the floor), and the seat
                            law's parameters (defaults and sources: data/default_chair.toml)
    [task.ground_force_target]  the rise also matches a measured vertical ground force: file (a
                            packaged target's name, or a .sto with time and grf_vertical_bw, relative
                            to the study file; time-normalized onto 0..t_f), weight (x its mean
                            squared error in BW^2; kneeforce.ocp.tasks.ground_force_target)
    [objective]             kind = "muscle_stress_squared" | "activation_squared" | "weighted_stress_squared",
                            weights = { VAS = 2.0 }, regularization, excitation_rate_regularization
                            (s^2, the weight of the integral of sum (du/dt)^2 dt; 0 turns it off),
                            tracking_weight (kneeforce track: the tracking term's weight, x the mean
                            squared angle error in rad^2)
    [solver]                method, transcription, intervals, tolerance, max_iterations, ...

Values use the same leaf format as the data files (a bare number in SI units, or
``{ value = ..., unit = "deg" }``).  Every key is validated; unknown keys, wrong types and
out-of-range values raise ParameterError naming the dotted study-file path and the allowed
range, e.g. ``model.ligaments.ACL.stiffness_scale: must be > 0 and <= 100, got -5``.

Scenarios shipped with the package (``data/scenarios/NAME.toml``) are study files; a study
argument that is not an existing file but a scenario name resolves to it
(``kneeforce run deep-squat``).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from ..config.parameters import Bundle, ModelParameters, Muscle, Person, model_data
from ..config.schema import ParameterError, _leaf, build, merge, read_toml, spec
from .definition import Problem, ProblemSettings

SECTIONS = ("model", "task", "objective", "solver", "meta")
MODEL_KEYS = ("knee", "ligaments", "body", "muscles")
META_KEYS = ("description", "name")
from ..model.ligaments import LIGAMENTS as LIGAMENT_NAMES  # noqa: E402 -- the four ligaments, named once
DEFAULT_SCENARIO = "paper"

_BUNDLE_META = {f.name: f.metadata for f in dataclasses.fields(Bundle)}
_MUSCLE_META = {f.name: f.metadata for f in dataclasses.fields(Muscle)}
_PERSON_META = {f.name: f.metadata for f in dataclasses.fields(Person)}
# per-ligament convenience keys: name -> field metadata (SI unit and range)
_LIGAMENT_KEYS = {
    "stiffness_scale": spec("1", gt=0, le=100, doc="multiplies every bundle's stiffness"),
    "stiffness": _BUNDLE_META["stiffness"],
    "reference_strain": _BUNDLE_META["reference_strain"],
    "remove": None,
}
_STRENGTH_SCALE = spec("1", gt=0, le=5, doc="multiplies F0")


# ----------------------------------------------------------------------------- scenarios
def _scenario_dir():
    return resources.files("kneeforce.data").joinpath("scenarios")


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with the package, the paper's first."""
    names = sorted(p.name[:-5] for p in _scenario_dir().iterdir() if p.name.endswith(".toml"))
    return sorted(names, key=lambda n: (n != DEFAULT_SCENARIO, n))


def scenarios() -> dict[str, str]:
    """{name: one-line description} of the packaged scenarios."""
    out = {}
    for name in scenario_names():
        meta = read_scenario(name).get("meta", {})
        out[name] = str(meta.get("description", "")).strip().splitlines()[0] if meta.get("description") else ""
    return out


def read_scenario(name: str) -> dict:
    p = _scenario_dir().joinpath(f"{name}.toml")
    if not p.is_file():
        raise FileNotFoundError(f"no scenario {name!r}; scenarios: {', '.join(scenario_names())}")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:  # a packaging bug, but say so clearly
        raise ParameterError(f"scenario {name}: not valid TOML: {e}")


def _looks_like_name(text: str) -> bool:
    return bool(text) and "/" not in text and "\\" not in text and not text.endswith(".toml") and text not in (".", "..")


# ----------------------------------------------------------------------------- reading
def load_toml_file(p: Path) -> dict:
    """Parse a TOML file; any parse problem becomes one ParameterError line."""
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{p}: not valid TOML: {e}")
    except UnicodeDecodeError:
        raise ParameterError(f"{p}: not valid TOML: not UTF-8 text")
    except RecursionError:
        raise ParameterError(f"{p}: not a study: nested too deeply")


def read_study(path: str | Path | None) -> dict:
    """The raw mapping of a study: a TOML file, or a packaged scenario by name; {} for None."""
    if path is None:
        return {}
    if isinstance(path, str) and not path.strip():       # Path("") would be the working directory
        raise FileNotFoundError(f"study {path!r}: an empty name; give a study file or a scenario name "
                                f"(scenarios: {', '.join(scenario_names())})")
    p = Path(path)
    try:
        is_file, exists = p.is_file(), p.exists()
    except (ValueError, OSError) as e:      # e.g. an embedded NUL byte
        raise FileNotFoundError(f"study file {str(path)!r}: not a usable path ({e})") from None
    if is_file:
        try:
            return _target_beside(_subject_beside(load_toml_file(p), p.parent), p.parent)
        except OSError as e:
            raise FileNotFoundError(f"study file {p}: cannot read: {e.strerror or e}")
    if exists:
        raise FileNotFoundError(f"study file {p}: not a file")
    text = str(path)
    if _looks_like_name(text):
        if text in scenario_names():
            return read_scenario(text)
        raise FileNotFoundError(f"{text!r} is neither a study file nor a scenario; scenarios: "
                                f"{', '.join(scenario_names())} (list them with 'kneeforce scenarios')")
    raise FileNotFoundError(f"study file not found: {p}")


def _subject_beside(data: dict, folder: Path) -> dict:
    """A study file's ``model.body.subject`` model file, relative to the study's folder."""
    body = data.get("model", {}).get("body") if isinstance(data.get("model"), Mapping) else None
    subject = body.get("subject") if isinstance(body, Mapping) else None
    if isinstance(subject, str) and subject.strip() and not Path(subject).is_absolute():
        body["subject"] = str(folder / subject)
    return data


def _target_beside(data: dict, folder: Path) -> dict:
    """A study file's ``task.ground_force_target.file``, relative to the study's folder (a
    packaged target's name, kneeforce.problem.target, stays a name)."""
    from .target import is_name, packaged_targets
    task = data.get("task")
    target = task.get("ground_force_target") if isinstance(task, Mapping) else None
    file = target.get("file") if isinstance(target, Mapping) else None
    if isinstance(file, str) and file.strip() and not Path(file).is_absolute():
        if not (is_name(file) and file in packaged_targets()):
            target["file"] = str(folder / file)
    return data


def problem_from_study(path: str | Path | None, subject=None) -> Problem:
    """The problem of a study file path or scenario name (None: the paper's problem);
    ``subject`` (a kneeforce.model.subject.Subject) replaces the study's ``model.body.subject``."""
    return problem_from_mapping(read_study(path), subject)


# ----------------------------------------------------------------------------- resolving
def problem_from_mapping(data: Any, subject=None) -> Problem:
    """Validate a study mapping and build its problem; ParameterError names the study path.
    ``subject``: as for problem_from_study."""
    try:
        return _problem_from_mapping(data, subject)
    except RecursionError:
        raise ParameterError("<study>: nested too deeply") from None


def _problem_from_mapping(data: Any, subject=None) -> Problem:
    if not isinstance(data, Mapping):
        raise ParameterError(f"<study>: must be a table, got {type(data).__name__}")
    for k in data:
        if k not in SECTIONS:
            shown = k if isinstance(k, str) and _BARE_KEY.fullmatch(k) else json.dumps(str(k))
            raise ParameterError(f"{shown}: unknown section; allowed: {', '.join(SECTIONS)}")
    _check_meta(data.get("meta", {}))
    for k in ("task", "objective", "solver"):
        if k in data and not isinstance(data[k], Mapping):
            raise ParameterError(f"{k}: must be a table, got {_type(data[k])}")
    for k in ("model", "task", "objective", "solver"):
        if k in data:
            check_keys(data[k], k)
            check_leaf_tables(data[k], k)
    section = "model"
    try:
        model = model_from_mapping(data.get("model", {}), subject)
        section = "task/objective/solver"
        settings_data = read_toml("default_problem")
        settings_data.pop("meta", None)
        overrides = {k: data[k] for k in ("task", "objective", "solver") if k in data}
        task = overrides.get("task")
        if isinstance(task, Mapping) and isinstance(task.get("chair"), Mapping):
            # a chair: the seat's parameters default to data/default_chair.toml
            chair = merge(read_toml("default_chair")["chair"], task["chair"])
            overrides["task"] = {**task, "chair": chair}
        settings = build(ProblemSettings, merge(settings_data, overrides))
    except (TypeError, OverflowError, AttributeError, KeyError, IndexError) as e:
        # a safety net: the schema should have named the field already
        raise ParameterError(f"{section}: invalid value ({type(e).__name__}: {e})") from None
    return Problem(model, settings).check()


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def check_keys(node, path: str) -> None:
    """Every key below ``node`` is a bare TOML key (letters, digits, _ and -): the schema has
    no other names, and this keeps every error message on one line."""
    if isinstance(node, Mapping):
        for k, v in node.items():
            if not isinstance(k, str) or not _BARE_KEY.fullmatch(k):
                raise ParameterError(f"{path}.{json.dumps(k) if isinstance(k, str) else repr(k)}: unknown key "
                                     f"(names are letters, digits, _ and -)")
            check_keys(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            check_keys(v, f"{path}[{i}]")


def check_leaf_tables(node, path: str) -> None:
    """Every ``{ value = ..., unit = ... }`` table below ``node`` has a string unit (and tag)."""
    if isinstance(node, Mapping):
        if "value" in node:
            for k in ("unit", "tag", "source", "note"):
                if k in node and not isinstance(node[k], str):
                    raise ParameterError(f"{path}.{k}: must be a string, got {node[k]!r}")
        for k, v in node.items():
            check_leaf_tables(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            check_leaf_tables(v, f"{path}[{i}]")


def model_from_mapping(model: Any, subject=None) -> ModelParameters:
    """ModelParameters from the ``[model]`` section of a study (paths reported as model.*), for
    the person of ``model.body.subject`` or ``subject`` (which replaces it; kneeforce.model.subject)."""
    if not isinstance(model, Mapping):
        raise ParameterError(f"model: must be a table, got {_type(model)}")
    for k in model:
        if k not in MODEL_KEYS:
            raise ParameterError(f"model.{k}: unknown key; allowed: {', '.join(MODEL_KEYS)}")
    for k in MODEL_KEYS:
        if k in model and not isinstance(model[k], Mapping):
            raise ParameterError(f"model.{k}: must be a table, got {_type(model[k])}")
    if "subject" in model.get("body", {}):
        body = dict(model["body"])
        raw = body.pop("subject")
        model = {**model, "body": body}
        if subject is None:
            subject = subject_of(raw)
    base = _model_without_subject(model)
    if subject is None:
        return base
    from ..model.subject import subject_model
    _check_subject_keys(model.get("body", {}), subject)
    try:
        return subject_model(base, subject)
    except ParameterError as e:
        raise ParameterError(f"model.body.subject: {e}") from None


SUBJECT_KEY = "model.body.subject"


def subject_of(raw, where: str = SUBJECT_KEY):
    """The Subject of a study's ``model.body.subject``: an OpenSim model file (a path) or
    ``{ height, mass }``; ParameterError names ``where`` and the reason."""
    import os

    from ..io.osim import OsimFileError
    from ..model.subject import Subject
    if isinstance(raw, (str, os.PathLike)) and str(raw).strip():
        try:
            return Subject.from_osim(raw)
        except OsimFileError as e:
            raise ParameterError(f"{where}: {e}") from None
    if isinstance(raw, Mapping):
        for k in raw:
            if k not in ("height", "mass"):
                raise ParameterError(f"{where}.{k}: unknown key; allowed: height, mass (a model file: "
                                     f"{where} = \"FILE.osim\")")
        missing = [k for k in ("height", "mass") if k not in raw]
        if missing:
            raise ParameterError(f"{where}.{missing[0]}: missing (a subject without a model file needs height "
                                 f"and mass)")
        return Subject.from_height_mass(_number(f"{where}.height", raw["height"], _PERSON_META["height"]),
                                        _number(f"{where}.mass", raw["mass"], _PERSON_META["mass"]), where)
    raise ParameterError(f"{where}: must be an OpenSim model file (\"FILE.osim\") or {{ height = M, mass = KG }}, "
                         f"got {raw!r}")


def _check_subject_keys(body: Mapping, subject) -> None:
    """A subject read from a model sets the segments, the heel and the pelvis scale: a study that
    sets one of them too is refused (one of the two would be lost)."""
    if subject.segments is None:
        return          # a height and a mass scale the study's own values
    segs = body.get("segments", {})
    for seg, fields_ in (segs.items() if isinstance(segs, Mapping) else ()):
        for k in (fields_ if isinstance(fields_, Mapping) else ()):
            raise ParameterError(f"model.body.segments.{seg}.{k}: {SUBJECT_KEY} sets it from its model; "
                                 f"leave one of them out")
    frames = body.get("frames", {})
    for k in ("heel_in_calcn", "height_scale"):
        if isinstance(frames, Mapping) and k in frames:
            raise ParameterError(f"model.body.frames.{k}: {SUBJECT_KEY} sets it from its model; leave one of them out")


def _model_without_subject(model: Mapping) -> ModelParameters:
    lig_in = dict(model.get("ligaments", {}))
    per_ligament = {k: lig_in.pop(k) for k in LIGAMENT_NAMES if k in lig_in}
    for name, ops in per_ligament.items():
        _check_ligament_ops(name, ops)
    data = model_data()
    body_muscles = model.get("body", {}).get("muscles", {})
    if not isinstance(body_muscles, Mapping):
        raise ParameterError(f"model.body.muscles: must be a table of named muscles, got {_type(body_muscles)}")
    # a study may add muscles: [model.body.muscles.NAME] with every field of a packaged one
    names = list(data["body"]["muscles"]) + [k for k in body_muscles if k not in data["body"]["muscles"]]
    scales, removed = _check_muscle_scales(model.get("muscles", {}), names)
    overrides = {k: v for k, v in (("knee", model.get("knee")), ("ligaments", lig_in),
                                   ("body", model.get("body"))) if v}
    data = merge(data, overrides)
    try:
        _apply_ligament_ops(data, per_ligament)
        _apply_muscle_scales(data, scales, removed)
        return build(ModelParameters, data)
    except ParameterError as e:
        raise ParameterError(f"model.{e}") from None


def _type(x) -> str:
    return type(x).__name__


def _check_meta(meta) -> None:
    if not isinstance(meta, Mapping):
        raise ParameterError(f"meta: must be a table, got {_type(meta)}")
    for k, v in meta.items():
        if k not in META_KEYS:
            k = k if isinstance(k, str) and _BARE_KEY.fullmatch(k) else json.dumps(str(k))
            raise ParameterError(f"meta.{k}: unknown key; allowed: {', '.join(META_KEYS)}")
        if not isinstance(v, str):
            raise ParameterError(f"meta.{k}: must be a string, got {v!r}")


def _number(path: str, raw, meta) -> float:
    """A scalar leaf (bare number or {value, unit}) in SI, validated against ``meta``."""
    return _leaf(path, raw, meta, None)


def _check_ligament_ops(name: str, ops) -> None:
    path = f"model.ligaments.{name}"
    if not isinstance(ops, Mapping):
        raise ParameterError(f"{path}: must be a table (keys: {', '.join(_LIGAMENT_KEYS)}), got {_type(ops)}")
    for k, v in ops.items():
        if k not in _LIGAMENT_KEYS:
            raise ParameterError(f"{path}.{k}: unknown key; allowed: {', '.join(_LIGAMENT_KEYS)}")
        if k == "remove":
            if not isinstance(v, bool):
                raise ParameterError(f"{path}.remove: must be true or false, got {v!r}")
        else:
            _number(f"{path}.{k}", v, _LIGAMENT_KEYS[k])
    if "stiffness" in ops and "stiffness_scale" in ops:
        raise ParameterError(f"{path}: give stiffness or stiffness_scale, not both")
    if ops.get("remove") and len(ops) > 1:
        other = min(k for k in ops if k != "remove")
        raise ParameterError(f"{path}.{other}: not allowed with remove = true")


def _apply_ligament_ops(data: dict, per_ligament: Mapping[str, Mapping]) -> None:
    """Apply [model.ligaments.ACL] remove / stiffness_scale / stiffness / reference_strain to
    every element of that ligament, in both element sets (bundles and the paper's).  A changed
    reference strain drops the stored slack length: the model then sets it from the new strain
    at the stored calibration pose (the other elements keep theirs)."""
    lig = data.get("ligaments")
    if not isinstance(lig, Mapping) or not isinstance(lig.get("bundles"), Mapping):
        return  # build() reports the malformed section
    lig = dict(lig)
    for key_set in ("bundles", "paper_elements"):
        bundles = lig.get(key_set)
        if not isinstance(bundles, Mapping):
            continue
        bundles = dict(bundles)
        for name, ops in per_ligament.items():
            path = f"ligaments.{name}"
            members = [b for b, v in bundles.items() if isinstance(v, Mapping) and v.get("ligament") == name]
            if ops.get("remove"):
                for b in members:
                    del bundles[b]
                continue
            if not members and ops and key_set == "bundles":
                raise ParameterError(f"{path}: the model has no bundle of this ligament")
            for b in members:
                entry = dict(bundles[b])
                bpath = f"ligaments.{key_set}.{b}"
                if "stiffness_scale" in ops:
                    k = _number(f"{bpath}.stiffness", entry.get("stiffness"), _BUNDLE_META["stiffness"])
                    entry["stiffness"] = k * _number(f"{path}.stiffness_scale", ops["stiffness_scale"],
                                                     _LIGAMENT_KEYS["stiffness_scale"])
                for key in ("stiffness", "reference_strain"):
                    if key in ops:
                        entry[key] = _number(f"{path}.{key}", ops[key], _LIGAMENT_KEYS[key])
                if "reference_strain" in ops:
                    entry.pop("slack_length", None)
                bundles[b] = entry
        lig[key_set] = bundles
    data["ligaments"] = lig


def _check_muscle_scales(muscles, names) -> tuple[dict, set]:
    """({None: global scale, name: per-muscle scale}, {removed muscles}) from [model.muscles]."""
    if not isinstance(muscles, Mapping):
        raise ParameterError(f"model.muscles: must be a table, got {_type(muscles)}")
    out, removed = {}, set()
    for k, v in muscles.items():
        path = f"model.muscles.{k}"
        if k == "strength_scale":
            out[None] = _number(path, v, _STRENGTH_SCALE)
        elif k in names:
            if not isinstance(v, Mapping):
                raise ParameterError(f"{path}: must be a table (keys: strength_scale, remove), got {_type(v)}")
            for kk, vv in v.items():
                if kk == "remove":
                    if not isinstance(vv, bool):
                        raise ParameterError(f"{path}.remove: must be true or false, got {vv!r}")
                    if vv:
                        removed.add(k)
                elif kk == "strength_scale":
                    out[k] = _number(f"{path}.strength_scale", vv, _STRENGTH_SCALE)
                else:
                    raise ParameterError(f"{path}.{kk}: unknown key; allowed: strength_scale, remove "
                                         f"(other muscle parameters: model.body.muscles.{k}.{kk})")
            if k in removed and k in out:
                raise ParameterError(f"{path}.strength_scale: not allowed with remove = true")
        else:
            raise ParameterError(f"{path}: unknown key; allowed: strength_scale, {', '.join(names)}")
    if removed and set(names) <= removed:
        raise ParameterError("model.muscles: cannot remove every muscle")
    return out, removed


def _apply_muscle_scales(data: dict, scales: Mapping, removed: set = frozenset()) -> None:
    if not scales and not removed:
        return
    body = data.get("body")
    muscles = body.get("muscles") if isinstance(body, Mapping) else None
    if not isinstance(muscles, Mapping):
        return  # build() reports it
    muscles = {k: v for k, v in muscles.items() if k not in removed}
    for name, entry in muscles.items():
        s = scales.get(None, 1.0) * scales.get(name, 1.0)
        if s == 1.0 or not isinstance(entry, Mapping):
            continue
        entry = dict(entry)
        entry["F0"] = s * _number(f"body.muscles.{name}.F0", entry.get("F0"), _MUSCLE_META["F0"])
        muscles[name] = entry
    body = dict(body)
    body["muscles"] = muscles
    data["body"] = body


# ----------------------------------------------------------------------------- helpers for sweeps
def set_path(data: dict, path: str, value) -> dict:
    """A deep copy of the study mapping ``data`` with the dotted ``path`` set to ``value``."""
    out = copy.deepcopy(dict(data))
    node = out
    keys = path.split(".")
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        elif not isinstance(nxt, dict):
            raise ParameterError(f"{'.'.join(keys[:i + 1])}: must be a table to set {path}, got {nxt!r}")
        node = nxt
    node[keys[-1]] = value
    return out


def merge_studies(base: Mapping, override: Mapping) -> dict:
    """``override`` on top of ``base`` (study mappings; leaves and {value, unit} tables replace)."""
    return merge(base, override)


def base_value(problem: Problem, data: Mapping, path: str) -> float:
    """The resolved SI value behind a study path (for relative sweeps). Convenience paths:
    scales are their study value (default 1); per-ligament stiffness/reference_strain need
    every bundle of that ligament to share one value."""
    keys = path.split(".")
    if keys[:2] == ["model", "muscles"]:
        node = data.get("model", {}).get("muscles", {})
        for k in keys[2:-1]:
            node = node.get(k, {}) if isinstance(node, Mapping) else {}
        v = node.get(keys[-1], 1.0) if isinstance(node, Mapping) else 1.0
        return _number(path, v, _STRENGTH_SCALE)
    if keys[:2] == ["model", "ligaments"] and len(keys) == 4 and keys[2] in LIGAMENT_NAMES:
        name, key = keys[2], keys[3]
        if key == "stiffness_scale":
            v = data.get("model", {}).get("ligaments", {}).get(name, {}).get(key, 1.0)
            return _number(path, v, _LIGAMENT_KEYS[key])
        if key not in ("stiffness", "reference_strain"):
            raise ParameterError(f"{path}: not a number to scale")
        vals = {getattr(b, key) for b in problem.model.ligaments.active.values() if b.ligament == name}
        if len(vals) != 1:
            raise ParameterError(f"{path}: the bundles of {name} differ ({sorted(vals)}); a relative "
                                 f"range needs one base value: sweep model.ligaments.bundles.<name>.{key}")
        return vals.pop()
    if keys[0] == "model":
        obj, rest = problem.model, keys[1:]
    elif keys[0] in ("task", "objective", "solver"):
        obj, rest = problem.settings, keys
    else:
        raise ParameterError(f"{path}: unknown section; allowed: model, task, objective, solver")
    for k in rest:
        if dataclasses.is_dataclass(obj) and k in {f.name for f in dataclasses.fields(obj)}:
            obj = getattr(obj, k)
        elif isinstance(obj, dict) and k in obj:
            obj = obj[k]
        else:
            raise ParameterError(f"{path}: no such parameter")
    if isinstance(obj, bool) or not isinstance(obj, (int, float)) or not math.isfinite(obj):
        raise ParameterError(f"{path}: not a number to scale")
    return float(obj)


__all__ = [
    "SECTIONS",
    "base_value",
    "merge_studies",
    "model_from_mapping",
    "problem_from_mapping",
    "problem_from_study",
    "read_scenario",
    "read_study",
    "scenario_names",
    "scenarios",
    "set_path",
]
