"""Study files: YAML text -> validated, frozen specs -> the list of cases.

A study file (DESIGN.md, "Study file"; full reference in ``docs/study-file.md``) describes a
sweep. :func:`load_study` reads it, checks *every* key at once and raises one
:class:`~pipeline.errors.StudyError` listing all problems, each as ``key.path = value: reason``
(e.g. ``shapes[1].superellipse.m = 0.3: must be >= 0.5``). Nothing runs before this passes.

==================  ==============================  ==========================================
key                 default                         meaning
==================  ==============================  ==========================================
``study``           (required)                      name; default store ``results/<study>.zarr``
``shapes``          (required)                      list of ``{family: {param: value|list}}``
``description``     ``""``                          free text
``seed``            ``2022``                        root seed (integer >= 0)
``box``             ``100.0``                       side of the periodic box
``d_eq``            ``5.0``                         equivalent circular diameter of every grain
``replicates``      ``1``                           realizations per sweep point (>= 1)
``packing``         ``[impenetrable, penetrable]``  one name or a list
``phi``             ``[0.5]``                       target fraction(s), each in (0, 1)
``penetrable``      fields of ``PenetrableOptions``  a list value sweeps that option
``impenetrable``    fields of ``ImpenetrableOptions``  a list value sweeps that option
``outputs.s2``      ``S2Options()``                 mapping, ``true`` (defaults) or ``false``/null
``outputs.s3``      off                             mapping of ``S3Options`` fields to turn it on
``outputs.psi6``    ``true``                        hexatic order of the centres
``backend``         ``auto``                        ``auto`` | ``numpy`` | ``cupy``
``cluster``         ``{}``                          see :class:`ClusterSpec`
==================  ==============================  ==========================================

Shape families: ``polygon: {sides}`` (``sides`` required, integer >= 3),
``superellipse: {kappa: 1.0, m: 1.0}`` (kappa >= 1, m >= 0.5) and ``disk: {}``. A list value
sweeps a parameter; several lists in one entry give their cartesian product.

The option sections are validated by introspecting the dataclasses of :mod:`pipeline.options`,
so a field added there is accepted here with its declared type and no change to this module.

Cases get stable keys (``superellipse-kappa1.5-m1.5-phi0.5-impenetrable-r0``) built from
their parameters, never from their position in the file, and seeds from
``SeedSequence(root seed, spawn_key = sha256(key))``: reordering the file or adding a sweep
point leaves every other case's seed unchanged.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from . import _validate as chk
from .errors import InvalidParameter, StudyError
from .options import ImpenetrableOptions, PenetrableOptions, S2Options, S3Options
from .packing import OPTION_CHECKS
from .shapes import make_shape

__all__ = ["StudySpec", "CaseSpec", "ClusterSpec", "load_study", "parse_study", "case_key"]

PACKINGS = ("impenetrable", "penetrable")
BACKENDS = ("auto", "numpy", "cupy")
CLUSTER_KINDS = ("local", "cuda", "slurm", "pbs", "sge", "lsf", "htcondor", "oar", "moab")
FAMILY_PARAMS = {"polygon": ("sides",), "superellipse": ("kappa", "m"), "disk": ()}
SHAPE_DEFAULTS = {"kappa": 1.0, "m": 1.0}
TOP_DEFAULTS = {
    "description": "",
    "seed": 2022,
    "box": 100.0,
    "d_eq": 5.0,
    "replicates": 1,
    "packing": list(PACKINGS),
    "phi": [0.5],
    "penetrable": {},
    "impenetrable": {},
    "outputs": {},
    "backend": "auto",
    "cluster": {},
}
REQUIRED = ("study", "shapes")
# Keys that change how a study runs, not what it computes: left out of the study hash so
# that moving a study to another cluster or backend resumes its store instead of refusing it.
UNHASHED = ("description", "backend", "cluster")

# Value rules of known option fields; a field added later gets the type check only.
_CHOICES = {
    ("impenetrable", "overlap"): ("exact", "sampled"),
    ("s2", "method"): ("fft", "lines"),
    ("s3", "method"): ("fft", "triangles"),
}
_RULES = {
    **{("penetrable", k): r for k, r in {"tolerance": {"gt": 0.0, "lt": 1.0},
                                         "max_attempts": {"ge": 1}}.items()},
    **{("impenetrable", k): r for k, r in {
        "polygon_vertices": {"ge": 4}, "sample_points": {"ge": 1}, "k_n": {"gt": 0.0},
        "k_t": {"ge": 0.0}, "gamma_n": {"ge": 0.0}, "gamma_t": {"ge": 0.0}, "mu": {"ge": 0.0},
        "dt": {"gt": 0.0}, "max_steps": {"ge": 1}, "density": {"gt": 0.0}}.items()},
    **{("s2", k): r for k, r in {"r_max": {"gt": 0.0}, "dr": {"gt": 0.0},
                                 "resolution": {"ge": 1}, "n_lines": {"ge": 1}}.items()},
    ("s3", "resolution"): {"ge": 1},
    ("s3", "n_triangles"): {"ge": 1},
}
_OPTION_CLASSES = {"penetrable": PenetrableOptions, "impenetrable": ImpenetrableOptions}


# --- specs -------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClusterSpec:
    """Where the cases run (``cluster:`` section; ``docs/clusters.md``).

    Attributes
    ----------
    kind : str
        ``local`` (a ``distributed.LocalCluster`` of worker processes), ``cuda``
        (``dask_cuda.LocalCUDACluster``, one worker per GPU) or a dask-jobqueue kind
        (``slurm``, ``pbs``, ``sge``, ``lsf``, ``htcondor``, ``oar``, ``moab``).
    address, scheduler_file : str or None
        Use an existing scheduler instead of starting a cluster.
    n_workers, threads_per_worker : int or None
        LocalCluster size; None picks ``os.cpu_count()`` workers of one thread.
    memory_limit : str or None
        Per-worker memory limit of a LocalCluster (e.g. ``"4GiB"``); None lets Dask choose.
    resources : dict
        Abstract resources every local worker advertises, e.g. ``{GPU: 1}``.
    jobs : int
        Batch jobs a jobqueue cluster is scaled to.
    options : dict
        Keyword arguments passed verbatim to the cluster class (jobqueue, dask-cuda).
    window : int or None
        Futures in flight; None is twice the cluster's threads.
    retries : int
        Scheduler-level retries of a task whose worker was lost.
    timeout : float
        Seconds to wait for a scheduler or the first worker.
    """

    kind: str = "local"
    address: str | None = None
    scheduler_file: str | None = None
    n_workers: int | None = None
    threads_per_worker: int | None = None
    memory_limit: str | None = None
    resources: dict = field(default_factory=dict)
    jobs: int = 1
    options: dict = field(default_factory=dict)
    window: int | None = None
    retries: int = 2
    timeout: float = 30.0


@dataclass(frozen=True)
class CaseSpec:
    """One sweep point: a shape, a target fraction, a packing and a replicate.

    Attributes
    ----------
    index : int
        Position along the store's ``case`` dimension.
    key : str
        Stable, human-readable identifier (see :func:`case_key`).
    family, sides, kappa, m : str, int, float, float
        ``polygon`` (``sides``; NaN kappa and m), ``superellipse`` or ``disk`` (1, 1); sides
        is 0 for the latter two.
    phi_target, packing, replicate : float, str, int
        The sweep point (``penetrable`` or ``impenetrable``; replicates count from 0).
    seed : int
        The case's derived seed, ``0 <= seed < 2**64``.
    box, d_eq : float
        Box side and equivalent diameter (box units).
    options, sweep : tuple of (str, object)
        Every field of the packing's options record, and the swept ones among them.
    s2, s3, psi6 : S2Options or None, S3Options or None, bool
        The requested outputs.
    """

    index: int
    key: str
    family: str
    sides: int
    kappa: float
    m: float
    phi_target: float
    packing: str
    replicate: int
    seed: int
    box: float
    d_eq: float
    options: tuple = ()
    sweep: tuple = ()
    s2: S2Options | None = None
    s3: S3Options | None = None
    psi6: bool = True

    def shape(self):
        """The :class:`~pipeline.shapes.Shape` of this case."""
        params = {"polygon": {"sides": self.sides}, "disk": {}}.get(
            self.family, {"kappa": self.kappa, "m": self.m}
        )
        return make_shape(self.family, d_eq=self.d_eq, **params)

    @property
    def pack_options(self) -> dict:
        """Keyword arguments of ``pack`` from the packing's options record."""
        return dict(self.options)

    @property
    def r(self) -> np.ndarray:
        """S2 distances ``0, dr, ..., r_max`` (box units), or an empty array without S2."""
        return s2_distances(self.s2)

    @property
    def sweep_coords(self) -> dict:
        """Swept option values as store coordinates, ``{"<packing>_<option>": value}``.

        The packing prefix keeps them apart from the store's variables and from the keyword
        arguments of ``Dataset.sel`` (``ds.sel(tolerance=...)`` means something else).
        """
        return {f"{self.packing}_{name}": v for name, v in self.sweep}

    @property
    def expected_particles(self) -> int:
        """Particle count of the packing rule (DESIGN.md, "Geometry conventions")."""
        return expected_particles(self.packing, self.phi_target, self.box, self.d_eq)


@dataclass(frozen=True)
class StudySpec:
    """A validated study: its settings, its cases and its identity (``hash``)."""

    name: str
    description: str
    seed: int
    box: float
    d_eq: float
    replicates: int
    packings: tuple
    phis: tuple
    penetrable: PenetrableOptions
    impenetrable: ImpenetrableOptions
    sweeps: dict  # packing -> ((option, (values, ...)), ...)
    s2: S2Options | None
    s3: S3Options | None
    psi6: bool
    backend: str
    cluster: ClusterSpec
    cases: tuple
    text: str
    source: str
    normalized: dict
    hash: str

    @property
    def default_store(self) -> str:
        return f"results/{self.name}.zarr"

    @property
    def sweep_names(self) -> tuple:
        """Store coordinates of the swept options, ``<packing>_<option>``, in file order."""
        return tuple(f"{p}_{n}" for p in self.packings for n, _ in self.sweeps.get(p, ()))

    @property
    def r(self) -> np.ndarray:
        return s2_distances(self.s2)


def s2_distances(opts: S2Options | None) -> np.ndarray:
    """``r = 0, dr, ..., r_max`` (r_max included, computed as ``k * dr`` to avoid drift)."""
    if opts is None:
        return np.zeros(0)
    n = int(round(opts.r_max / opts.dr))
    return np.arange(n + 1) * float(opts.dr)


def expected_particles(packing: str, phi: float, box: float, d_eq: float) -> int:
    """``round(-ln(1-phi) box^2/A)`` (penetrable) or ``round(phi box^2/A)`` (impenetrable)."""
    area = math.pi * d_eq**2 / 4.0
    if packing == "penetrable":
        return int(round(-math.log1p(-phi) * box**2 / area))
    return int(round(phi * box**2 / area))


def _num(v) -> str:
    """Canonical number text of keys: 12 significant digits, no trailing zeros."""
    return format(float(v), ".12g")


def case_key(family, sides, kappa, m, phi, packing, replicate, sweep=()) -> str:
    """Stable key of a case, e.g. ``polygon-sides4-phi0.5-impenetrable-r0``."""
    shape = {
        "polygon": f"polygon-sides{int(sides)}",
        "disk": "disk",
    }.get(family, f"superellipse-kappa{_num(kappa)}-m{_num(m)}")
    extra = "".join(
        f"-{n}{_num(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v}"
        for n, v in sweep
    )
    return f"{shape}-phi{_num(phi)}-{packing}{extra}-r{int(replicate)}"


def case_seed(root: int, key: str) -> int:
    """``SeedSequence(root, spawn_key=sha256(key)[:16] as 4 uint32)`` -> one uint64."""
    words = np.frombuffer(hashlib.sha256(key.encode()).digest()[:16], dtype="<u4")
    ss = np.random.SeedSequence(entropy=root, spawn_key=tuple(int(w) for w in words))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def _options(errs, path, raw, cls, section, *, sweep, box=None):
    """Validate one option section against its dataclass; returns (values, sweeps)."""
    specs = {f.name: f for f in fields(cls)}
    raw = chk.mapping(errs, path, raw, allowed=tuple(specs))
    if raw is chk.BAD:
        return chk.BAD, ()
    values, sweeps = {}, []
    for name, f in specs.items():
        if name not in raw:
            continue
        p, v = f"{path}.{name}", raw[name]
        types = chk.field_types(f.type)
        rules = dict(_RULES.get((section, name), {}))
        if section == "s3" and name in ("r1", "r2"):
            rules.update(ge=0.0, **({"le": box / 2} if box is not None else {}))
        if section == "s3" and name == "theta":
            rules.update(ge=0.0, le=180.0)
        choices = _CHOICES.get((section, name))
        if choices:
            def check(e, q, x, choices=choices):
                return chk.choice(e, q, x, choices)
        else:
            def check(e, q, x, types=types, rules=rules):
                return chk.typed(e, q, x, types, rules)
        if section in ("penetrable", "impenetrable") and name in OPTION_CHECKS:
            check = _with_pack_check(check, *OPTION_CHECKS[name])
        if isinstance(v, list) and list not in types:
            if not sweep:
                errs.append(f"{p} = {chk.show(v)}: must be a single value (outputs are not swept)")
                continue
            got = chk.listed(errs, p, v, check)
            if got is not chk.BAD:
                values[name] = got[0]
                if len(got) > 1:
                    sweeps.append((name, tuple(got)))
            continue
        got = check(errs, p, v)
        if got is not chk.BAD:
            values[name] = tuple(got) if isinstance(got, list) else got
    return values, tuple(sweeps)


def _with_pack_check(check, ok, expected):
    """``check`` followed by the packer's own check of the value (``OPTION_CHECKS``)."""
    def both(e, q, x):
        got = check(e, q, x)
        if got is chk.BAD:
            return got
        try:
            good = ok(got)
        except TypeError:
            good = False
        if not good:
            e.append(f"{q} = {chk.show(x)}: must be {expected}")
            return chk.BAD
        return got
    return both


def _build(errs, path, cls, values):
    """Instantiate an options record; a kernel's own refusal is reported at ``path``."""
    try:
        return cls(**{k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()})
    except (InvalidParameter, TypeError, ValueError) as exc:
        errs.append(f"{path}: {exc}")
        return None


# --- sections ------------------------------------------------------------------------------
def _shapes(errs, raw, d_eq, box):
    """``shapes:`` -> list of (path, family, {param: [values]}), plus the expanded shapes."""
    if not isinstance(raw, list) or not raw:
        errs.append(f"shapes = {chk.show(raw)}: must be a non-empty list of {{family: {{...}}}}")
        return [], []
    entries, expanded, seen = [], [], {}
    for i, item in enumerate(raw):
        p = f"shapes[{i}]"
        if not isinstance(item, dict) or len(item) != 1:
            errs.append(f"{p} = {chk.show(item)}: must be one mapping {{family: {{params}}}}, "
                        f"family one of {', '.join(FAMILY_PARAMS)}")
            continue
        (family, params), = item.items()
        if family not in FAMILY_PARAMS:
            errs.append(f"{p}.{family}: unknown shape family "
                        f"(expected one of {', '.join(FAMILY_PARAMS)})")
            continue
        p = f"{p}.{family}"
        params = chk.mapping(errs, p, params, allowed=FAMILY_PARAMS[family])
        if params is chk.BAD:
            continue
        if family == "polygon" and "sides" not in params:
            errs.append(f"{p}.sides: missing (a polygon needs its number of sides)")
            continue
        lists = {}
        for name in FAMILY_PARAMS[family]:
            v = params.get(name, SHAPE_DEFAULTS.get(name))
            rule = {"sides": dict(integer=True, ge=3), "kappa": dict(ge=1.0),
                    "m": dict(ge=0.5, le=1e4)}[name]
            got = chk.listed(errs, f"{p}.{name}", v,
                             lambda e, q, x, r=rule: chk.number(e, q, x, **r))
            if got is not chk.BAD:
                lists[name] = got
        if len(lists) != len(FAMILY_PARAMS[family]):
            continue
        entries.append((p, family, lists))
        for combo in itertools.product(*lists.values()):
            params = dict(zip(lists, combo, strict=True))
            sig = (family, tuple(sorted(params.items())))
            if sig in seen:
                errs.append(f"{p} = {chk.show(params)}: duplicate shape (already in {seen[sig]})")
                continue
            seen[sig] = p
            try:
                shape = make_shape(family, d_eq=d_eq, **params)
            except InvalidParameter as exc:
                errs.append(f"{p}: {exc}")
                continue
            if box is not None and box <= 2.0 * shape.circumradius:
                errs.append(f"box = {box:g}: must exceed the diameter "
                            f"{2 * shape.circumradius:.4g} of {p} {shape.label}")
                continue
            expanded.append((family, params))
    return entries, expanded


def _cluster(errs, raw) -> ClusterSpec | None:
    names = tuple(f.name for f in fields(ClusterSpec))
    raw = chk.mapping(errs, "cluster", raw, allowed=names)
    if raw is chk.BAD:
        return None
    out = {}
    for name, v in raw.items():
        p = f"cluster.{name}"
        if name not in names:
            continue  # reported by chk.mapping
        if name == "kind":
            got = chk.choice(errs, p, v, CLUSTER_KINDS)
        elif name in ("address", "scheduler_file"):
            got = v if isinstance(v, str) and v else chk.BAD
            if got is chk.BAD:
                errs.append(f"{p} = {chk.show(v)}: must be a non-empty string")
        elif name == "memory_limit":
            got = str(v) if isinstance(v, str) or chk.is_number(v) else chk.BAD
            if got is chk.BAD:
                errs.append(f"{p} = {chk.show(v)}: must be a size such as '4GiB'")
        elif name in ("resources", "options"):
            got = chk.mapping(errs, p, v)
            if got is not chk.BAD and name == "resources":
                for k, amount in got.items():
                    if chk.number(errs, f"{p}.{k}", amount, gt=0.0) is chk.BAD:
                        got = chk.BAD
        elif name == "timeout":
            got = chk.number(errs, p, v, gt=0.0)
        else:  # n_workers, threads_per_worker, jobs, window, retries
            got = chk.number(errs, p, v, integer=True, ge=0 if name == "retries" else 1)
        if got is not chk.BAD:
            out[name] = got
    if out.get("address") and out.get("scheduler_file"):
        errs.append("cluster.address: give either address or scheduler_file, not both")
    if (out.get("address") or out.get("scheduler_file")) and out.get("kind", "local") != "local":
        errs.append(f"cluster.kind = {out['kind']!r}: not used with an existing scheduler "
                    "(drop kind or address)")
    return ClusterSpec(**out)


def _outputs(errs, raw, box):
    raw = chk.mapping(errs, "outputs", raw, allowed=("s2", "s3", "psi6"))
    if raw is chk.BAD:
        return chk.BAD
    out = {}
    for name, cls, default_on in (("s2", S2Options, True), ("s3", S3Options, False)):
        v = raw.get(name, {} if default_on else None)
        if v is False or v is None:
            out[name] = None
            continue
        if v is True:
            v = {}
        values, _ = _options(errs, f"outputs.{name}", v, cls, name, sweep=False, box=box)
        if values is chk.BAD:
            continue
        opts = _build(errs, f"outputs.{name}", cls, values)
        if opts is None:
            continue
        if name == "s2":
            ok = True
            if box is not None and opts.r_max > box / 2:
                errs.append(f"outputs.s2.r_max = {opts.r_max:g}: must be <= box/2 = {box / 2:g}")
                ok = False
            n = opts.r_max / opts.dr
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                errs.append(f"outputs.s2.dr = {opts.dr:g}: must divide r_max = {opts.r_max:g}")
                ok = False
            if not ok:
                continue
        out[name] = opts
    psi6 = raw.get("psi6", True)
    if not isinstance(psi6, bool):
        errs.append(f"outputs.psi6 = {chk.show(psi6)}: must be true or false")
    out["psi6"] = bool(psi6) if isinstance(psi6, bool) else True
    return out


# --- entry points --------------------------------------------------------------------------
def load_study(path) -> StudySpec:
    """Read and validate a study file.

    Parameters
    ----------
    path : str or path-like
        The YAML file.

    Returns
    -------
    StudySpec

    Raises
    ------
    StudyError
        Missing or unreadable file, YAML syntax error, or any invalid key (all listed).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: cannot read the study file ({exc})") from None
    return parse_study(text, source=str(path))


def parse_study(text: str, source: str = "<study>") -> StudySpec:
    """Validate the text of a study file (see :func:`load_study`)."""
    raw = chk.load_yaml(text, source)
    if raw is None:
        raise StudyError(f"{source}: the study file is empty")
    if not isinstance(raw, dict):
        raise StudyError(f"{source}: must be a mapping of keys (study, shapes, ...), "
                         f"got {type(raw).__name__}")
    errs: list[str] = []
    allowed = REQUIRED + tuple(TOP_DEFAULTS)
    chk.mapping(errs, "", raw, allowed=allowed)
    for k in REQUIRED:
        if k not in raw:
            errs.append(f"{k}: missing (required)")
    get = {**TOP_DEFAULTS, **raw}.get

    name = get("study")
    if "study" in raw and (not isinstance(name, str) or not re.fullmatch(r"[\w.-]+", name)):
        errs.append(f"study = {chk.show(name)}: must be a name of letters, digits, '_', '.', '-'")
    description = get("description")
    if not isinstance(description, str):
        errs.append(f"description = {chk.show(description)}: must be a string")
    seed = chk.number(errs, "seed", get("seed"), integer=True, ge=0, lt=2.0**128)
    box = chk.number(errs, "box", get("box"), gt=0.0)
    d_eq = chk.number(errs, "d_eq", get("d_eq"), gt=0.0)
    replicates = chk.number(errs, "replicates", get("replicates"), integer=True, ge=1)
    packings = chk.listed(errs, "packing", get("packing"),
                          lambda e, p, x: chk.choice(e, p, x, PACKINGS))
    phis = chk.listed(errs, "phi", get("phi"), lambda e, p, x: chk.number(e, p, x, gt=0, lt=1))
    backend = chk.choice(errs, "backend", get("backend"), BACKENDS)
    box_ok = box if box is not chk.BAD else None
    d_ok = d_eq if d_eq is not chk.BAD else 5.0
    entries, shapes = [], []
    if "shapes" in raw:
        entries, shapes = _shapes(errs, raw["shapes"], d_ok, box_ok)

    pack_opts, sweeps = {}, {}
    for section, cls in _OPTION_CLASSES.items():
        values, sw = _options(errs, section, get(section), cls, section, sweep=True)
        if values is chk.BAD:
            continue
        sweeps[section] = sw
        pack_opts[section] = _build(errs, section, cls, values)
        for opt, vals in sw:  # every swept value must be acceptable to the record too
            for v in vals[1:]:
                _build(errs, f"{section}.{opt} = {chk.show(v)}", cls, {**values, opt: v})
    outputs = _outputs(errs, get("outputs"), box_ok)
    cluster = _cluster(errs, get("cluster"))

    if not errs:  # cases need every section valid
        cases = _expand(errs, name, seed, box, d_eq, replicates, packings, phis, shapes,
                        pack_opts, sweeps, outputs)
        _reachable(errs, cases, phis)
    if errs:
        head = errs[0] if len(errs) == 1 else f"{len(errs)} problems: " + "; ".join(errs)
        exc = StudyError(f"{source}: {head}")
        exc.problems = list(errs)
        raise exc

    normalized = {
        "study": name, "description": description, "seed": seed, "box": box, "d_eq": d_eq,
        "replicates": replicates, "packing": packings, "phi": phis,
        "shapes": [{fam: dict(lists)} for _, fam, lists in entries],
        "penetrable": _sweep_view(pack_opts["penetrable"], sweeps["penetrable"]),
        "impenetrable": _sweep_view(pack_opts["impenetrable"], sweeps["impenetrable"]),
        "outputs": {"s2": asdict(outputs["s2"]) if outputs["s2"] else None,
                    "s3": asdict(outputs["s3"]) if outputs["s3"] else None,
                    "psi6": outputs["psi6"]},
        "backend": backend, "cluster": asdict(cluster),
    }
    normalized = json.loads(json.dumps(normalized, sort_keys=True))
    hashed = {k: v for k, v in normalized.items() if k not in UNHASHED}
    digest = hashlib.sha256(
        json.dumps(hashed, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    return StudySpec(
        name=name, description=description, seed=seed, box=box, d_eq=d_eq,
        replicates=replicates, packings=tuple(packings), phis=tuple(phis),
        penetrable=pack_opts["penetrable"], impenetrable=pack_opts["impenetrable"],
        sweeps=sweeps, s2=outputs["s2"], s3=outputs["s3"], psi6=outputs["psi6"],
        backend=backend, cluster=cluster, cases=tuple(cases), text=text, source=source,
        normalized=normalized, hash=digest,
    )


def _reachable(errs, cases, phis) -> None:
    """Refuse impenetrable cases the DEM cannot pack (phi at or above the shape's densest
    packing, a box too small for its cell list): :func:`pipeline.packing.dem.check_request`,
    once per distinct shape, phi and options."""
    from .packing.dem import check_request  # noqa: PLC0415 - the packer, only when needed

    seen, reported = set(), set()
    for c in cases:
        sig = (c.family, c.sides, c.kappa, c.m, c.phi_target, c.options)
        if c.packing != "impenetrable" or sig in seen:
            continue
        seen.add(sig)
        shape = c.shape()
        try:
            check_request(shape, c.phi_target, c.box, ImpenetrableOptions(**dict(c.options)))
        except InvalidParameter as exc:
            where = (f"phi[{phis.index(c.phi_target)}] = {c.phi_target:g}" if exc.name == "phi"
                     else f"{exc.name} = {exc.value:g}")
            msg = f"{where} (impenetrable {shape.label}): {exc.reason}"
            if msg not in reported:
                reported.add(msg)
                errs.append(msg)


def _sweep_view(opts, sweeps) -> dict:
    """Options record as a dict, swept fields shown as their lists."""
    d = asdict(opts)
    d.update({n: list(v) for n, v in sweeps})
    return d


def _expand(errs, name, seed, box, d_eq, replicates, packings, phis, shapes, pack_opts,
            sweeps, outputs) -> list:
    """The cartesian product shapes x phi x packing x swept options x replicates."""
    cases, keys = [], set()
    for family, params in shapes:
        sides = int(params.get("sides", 0))
        kappa = float(params.get("kappa", 1.0)) if family != "polygon" else math.nan
        m = float(params.get("m", 1.0)) if family != "polygon" else math.nan
        for phi in phis:
            for packing in packings:
                base = asdict(pack_opts[packing])
                names = [n for n, _ in sweeps[packing]]
                for combo in itertools.product(*(v for _, v in sweeps[packing])):
                    sweep = tuple(zip(names, combo, strict=True))
                    options = tuple({**base, **dict(sweep)}.items())
                    for rep in range(replicates):
                        key = case_key(family, sides, kappa, m, phi, packing, rep, sweep)
                        if key in keys:  # values equal to 12 digits
                            errs.append(f"shapes: duplicate case {key}")
                            continue
                        keys.add(key)
                        cases.append(CaseSpec(
                            index=len(cases), key=key, family=family, sides=sides,
                            kappa=kappa, m=m, phi_target=phi, packing=packing, replicate=rep,
                            seed=case_seed(seed, key), box=box, d_eq=d_eq, options=options,
                            sweep=sweep, s2=outputs["s2"], s3=outputs["s3"],
                            psi6=outputs["psi6"],
                        ))
    return cases
