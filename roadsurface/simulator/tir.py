"""Magic Formula 5.2 tyre property files (``.tir``) and the parameter set they hold.

A ``.tir`` file (the MDI / TNO "PAC2002" property-file format used by MF-Tyre 5.2)
is a plain-text file of ``[SECTION]`` headers and ``KEY = value`` lines; ``$`` and
``!`` start comments, strings are quoted; table sections such as ``[SHAPE]``
(a ``{...}`` header and rows of numbers) are skipped. :func:`read_tir` reads the keys the
MF 5.2 equations of :mod:`roadsurface.simulator.tyre` use into a frozen
:class:`TyreParams` (attribute = key in lower case) and :func:`write_tir` writes
one back. Keys the model does not use (``QSX1``, ``VERTICAL_DAMPING``, ...) are
accepted and ignored.

Missing keys are an error listing all of them, except the scaling factors
``L*`` (``LFZO``, ``LMUX``, ...), which the MF 5.2 standard defines as 1 when
absent. Sign convention: Pacejka 2012 ch. 4 (a positive slip angle gives a
positive side force), so ``PKY1 > 0`` and ``PDY1 > 0``; a file in the TNO ISO-W
convention (``PKY1 < 0``) is rejected with a message saying so, as is a file
whose ``FITTYP`` is not an MF 5.x one (MF 6.1 files have other Ky equations).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from roadsurface._io import write_text

__all__ = ["TIR_SECTIONS", "TirFileError", "TyreParams", "format_tir", "read_tir", "write_tir"]


class TirFileError(ValueError):
    """A ``.tir`` file (or a parameter set) is malformed; the message names file, line and key."""


@dataclass(frozen=True)
class TyreParams:
    """MF 5.2 tyre coefficients, attribute names = ``.tir`` keys in lower case.

    Units SI (m, N, rad, s). The scaling factors ``l*`` default to 1. ``source``
    names the file the set came from (used in error messages). Helpers:
    :attr:`nominal_load`, :attr:`relaxation_length_x`, :attr:`relaxation_length_y`;
    ``unloaded_radius`` and ``vertical_stiffness`` are fields.

    Example
    -------
    >>> from roadsurface.simulator.tyre import default_tyre
    >>> p = default_tyre()
    >>> p.nominal_load, round(p.unloaded_radius, 3)
    (4000.0, 0.316)
    """

    # [MODEL]
    longvl: float  # reference speed V0 (m/s)
    vxlow: float  # low-speed threshold (m/s)
    # [DIMENSION]
    unloaded_radius: float  # unloaded radius R0 (m)
    width: float  # section width (m)
    # [VERTICAL]
    fnomin: float  # nominal wheel load Fz0 (N)
    vertical_stiffness: float  # Cz (N/m)
    breff: float  # effective rolling radius, low-load stiffness factor
    dreff: float  # effective rolling radius, peak value factor
    freff: float  # effective rolling radius, high-load factor
    # [LONGITUDINAL_COEFFICIENTS]
    pcx1: float  # shape factor Cx
    pdx1: float  # peak friction mu_x at Fz0
    pdx2: float  # variation of mu_x with load
    pdx3: float  # variation of mu_x with camber squared
    pex1: float  # curvature Ex at Fz0
    pex2: float  # variation of Ex with load
    pex3: float  # variation of Ex with load squared
    pex4: float  # Ex asymmetry drive / brake
    pkx1: float  # slip stiffness Kx/Fz at Fz0
    pkx2: float  # variation of Kx/Fz with load
    pkx3: float  # exponent in the load dependence of Kx/Fz
    phx1: float  # horizontal shift at Fz0
    phx2: float  # variation of horizontal shift with load
    pvx1: float  # vertical shift Svx/Fz at Fz0
    pvx2: float  # variation of vertical shift with load
    rbx1: float  # slope factor of Gxa
    rbx2: float  # variation of that slope with kappa
    rcx1: float  # shape factor of Gxa
    rex1: float  # curvature of Gxa
    rex2: float  # variation of that curvature with load
    rhx1: float  # shift of Gxa
    ptx1: float  # relaxation length sigma_kappa/R0 at Fz0
    ptx2: float  # variation of that with load
    ptx3: float  # exponent of that with load
    # [LATERAL_COEFFICIENTS]
    pcy1: float  # shape factor Cy
    pdy1: float  # peak friction mu_y at Fz0
    pdy2: float  # variation of mu_y with load
    pdy3: float  # variation of mu_y with camber squared
    pey1: float  # curvature Ey at Fz0
    pey2: float  # variation of Ey with load
    pey3: float  # Ey asymmetry (zero: symmetric tyre)
    pey4: float  # variation of Ey with camber
    pky1: float  # maximum of Ky/Fz0
    pky2: float  # load at which Ky peaks, / Fz0
    pky3: float  # variation of Ky with |camber|
    phy1: float  # horizontal shift at Fz0
    phy2: float  # variation of horizontal shift with load
    phy3: float  # horizontal shift with camber
    pvy1: float  # vertical shift Svy/Fz at Fz0
    pvy2: float  # variation of vertical shift with load
    pvy3: float  # vertical shift with camber
    pvy4: float  # variation of camber shift with load
    rby1: float  # slope factor of Gyk
    rby2: float  # variation of that slope with alpha
    rby3: float  # alpha shift in that slope
    rcy1: float  # shape factor of Gyk
    rey1: float  # curvature of Gyk
    rey2: float  # variation of that curvature with load
    rhy1: float  # shift of Gyk
    rhy2: float  # variation of that shift with load
    rvy1: float  # kappa-induced side force Svyk/(mu_y Fz) at Fz0
    rvy2: float  # variation of that with load
    rvy3: float  # variation of that with camber
    rvy4: float  # variation of that with alpha
    rvy5: float  # variation of that with kappa
    rvy6: float  # variation of that with atan(kappa)
    pty1: float  # peak of sigma_alpha/R0
    pty2: float  # load at which sigma_alpha peaks, / Fz0
    # [ROLLING_COEFFICIENTS]
    qsy1: float  # rolling resistance coefficient
    qsy2: float  # rolling resistance depending on Fx
    qsy3: float  # rolling resistance depending on speed
    qsy4: float  # rolling resistance depending on speed^4
    # [ALIGNING_COEFFICIENTS]
    qbz1: float  # trail slope factor Bt at Fz0
    qbz2: float  # variation of Bt with load
    qbz3: float  # variation of Bt with load squared
    qbz4: float  # variation of Bt with camber
    qbz5: float  # variation of Bt with |camber|
    qbz9: float  # slope factor Br of residual torque
    qbz10: float  # slope factor Br of residual torque, By Cy part
    qcz1: float  # trail shape factor Ct
    qdz1: float  # peak trail Dt/R0 at Fz0
    qdz2: float  # variation of peak trail with load
    qdz3: float  # variation of peak trail with camber
    qdz4: float  # variation of peak trail with camber squared
    qdz6: float  # residual torque Dr/(Fz R0) at Fz0
    qdz7: float  # variation of residual torque with load
    qdz8: float  # residual torque with camber
    qdz9: float  # variation of camber residual torque with load
    qez1: float  # trail curvature Et at Fz0
    qez2: float  # variation of Et with load
    qez3: float  # variation of Et with load squared
    qez4: float  # variation of Et with trail slope sign
    qez5: float  # variation of Et with camber and slope sign
    qhz1: float  # trail horizontal shift at Fz0
    qhz2: float  # variation of that with load
    qhz3: float  # trail horizontal shift with camber
    qhz4: float  # variation of that with load
    ssz1: float  # moment arm of Fx, s/R0
    ssz2: float  # variation of that with Fy/Fz0
    ssz3: float  # variation of that with camber
    ssz4: float  # variation of that with load and camber
    # [SCALING_COEFFICIENTS]
    lfzo: float = 1.0  # nominal load
    lcx: float = 1.0  # Fx shape factor
    lmux: float = 1.0  # Fx peak friction (road friction enters via lambda_mu)
    lex: float = 1.0  # Fx curvature
    lkx: float = 1.0  # Fx slip stiffness
    lhx: float = 1.0  # Fx horizontal shift
    lvx: float = 1.0  # Fx vertical shift
    lgax: float = 1.0  # camber for Fx
    lcy: float = 1.0  # Fy shape factor
    lmuy: float = 1.0  # Fy peak friction (road friction enters via lambda_mu)
    ley: float = 1.0  # Fy curvature
    lky: float = 1.0  # cornering stiffness
    lhy: float = 1.0  # Fy horizontal shift
    lvy: float = 1.0  # Fy vertical shift
    lgay: float = 1.0  # camber for Fy
    ltr: float = 1.0  # pneumatic trail peak
    lres: float = 1.0  # residual torque offset
    lgaz: float = 1.0  # camber for Mz
    lxal: float = 1.0  # alpha influence on Fx
    lyka: float = 1.0  # kappa influence on Fy
    lvyka: float = 1.0  # kappa-induced side force
    ls: float = 1.0  # moment arm of Fx
    lsgkp: float = 1.0  # longitudinal relaxation length
    lsgal: float = 1.0  # lateral relaxation length
    lmy: float = 1.0  # rolling resistance moment

    source: str = ""  # file the parameters came from ("" when built in code)

    def __post_init__(self) -> None:
        where = f" in {self.source}" if self.source else ""
        for f in dataclasses.fields(self):
            if f.name == "source":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TirFileError(f"{f.name.upper()}{where}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise TirFileError(f"{f.name.upper()}{where}: value {value!r} is not finite")
        positive = (
            "fnomin", "unloaded_radius", "width", "vertical_stiffness", "longvl",
            "pcx1", "pdx1", "pkx1", "pcy1", "pdy1", "pky2", "qcz1", "lfzo",
        )
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise TirFileError(
                    f"{name.upper()}{where} must be > 0, got {getattr(self, name)!r}"
                )
        if self.pky1 <= 0.0:
            raise TirFileError(
                f"PKY1{where} = {self.pky1!r} <= 0: this looks like a file in the TNO ISO-W "
                "sign convention (positive slip angle -> negative Fy). roadsurface uses the "
                "Pacejka 2012 ch. 4 convention (positive slip angle -> positive Fy, PKY1 > 0); "
                "convert the file (mirror the lateral coefficients) before use"
            )

    # ------------------------------------------------------------------ helpers
    @property
    def nominal_load(self) -> float:
        """Nominal wheel load Fz0 = FNOMIN (N)."""
        return self.fnomin

    @property
    def relaxation_length_x(self) -> float:
        """Longitudinal relaxation length sigma_kappa at Fz = FNOMIN (m).

        sigma_kappa = Fz (PTX1 + PTX2 dfz) exp(-PTX3 dfz) (R0 / Fz0') LSGKP (MF-Tyre 5.2
        relaxation length, Pacejka 2012 sec. 4.3.2 style), Fz0' = FNOMIN LFZO; equals
        PTX1 R0 when LFZO = LSGKP = 1. :func:`roadsurface.simulator.tyre.relaxation_lengths`
        evaluates it at any load.
        """
        fz0p = self.fnomin * self.lfzo
        dfz = self.fnomin / fz0p - 1.0
        return (
            self.fnomin
            * (self.ptx1 + self.ptx2 * dfz)
            * math.exp(-self.ptx3 * dfz)
            * (self.unloaded_radius / fz0p)
            * self.lsgkp
        )

    @property
    def relaxation_length_y(self) -> float:
        """Lateral relaxation length sigma_alpha at Fz = FNOMIN, zero camber (m).

        sigma_alpha = PTY1 sin(2 atan(Fz / (PTY2 Fz0'))) R0 LFZO LSGAL (MF-Tyre 5.2).
        """
        return (
            self.pty1
            * math.sin(2.0 * math.atan(1.0 / (self.pty2 * self.lfzo)))
            * self.unloaded_radius
            * self.lfzo
            * self.lsgal
        )


#: The ``.tir`` section each parameter is written to (and conventionally read from;
#: the reader accepts a key in any section).
TIR_SECTIONS: dict[str, tuple[str, ...]] = {
    "MODEL": (
        "longvl", "vxlow",
    ),
    "DIMENSION": (
        "unloaded_radius", "width",
    ),
    "VERTICAL": (
        "fnomin", "vertical_stiffness", "breff", "dreff", "freff",
    ),
    "LONGITUDINAL_COEFFICIENTS": (
        "pcx1", "pdx1", "pdx2", "pdx3", "pex1", "pex2", "pex3", "pex4",
        "pkx1", "pkx2", "pkx3", "phx1", "phx2", "pvx1", "pvx2", "rbx1",
        "rbx2", "rcx1", "rex1", "rex2", "rhx1", "ptx1", "ptx2", "ptx3",
    ),
    "LATERAL_COEFFICIENTS": (
        "pcy1", "pdy1", "pdy2", "pdy3", "pey1", "pey2", "pey3", "pey4",
        "pky1", "pky2", "pky3", "phy1", "phy2", "phy3", "pvy1", "pvy2",
        "pvy3", "pvy4", "rby1", "rby2", "rby3", "rcy1", "rey1", "rey2",
        "rhy1", "rhy2", "rvy1", "rvy2", "rvy3", "rvy4", "rvy5", "rvy6",
        "pty1", "pty2",
    ),
    "ROLLING_COEFFICIENTS": (
        "qsy1", "qsy2", "qsy3", "qsy4",
    ),
    "ALIGNING_COEFFICIENTS": (
        "qbz1", "qbz2", "qbz3", "qbz4", "qbz5", "qbz9", "qbz10", "qcz1",
        "qdz1", "qdz2", "qdz3", "qdz4", "qdz6", "qdz7", "qdz8", "qdz9",
        "qez1", "qez2", "qez3", "qez4", "qez5", "qhz1", "qhz2", "qhz3",
        "qhz4", "ssz1", "ssz2", "ssz3", "ssz4",
    ),
    "SCALING_COEFFICIENTS": (
        "lfzo", "lcx", "lmux", "lex", "lkx", "lhx", "lvx", "lgax",
        "lcy", "lmuy", "ley", "lky", "lhy", "lvy", "lgay", "ltr",
        "lres", "lgaz", "lxal", "lyka", "lvyka", "ls", "lsgkp", "lsgal",
        "lmy",
    ),
}

_SCALING_KEYS = frozenset(TIR_SECTIONS["SCALING_COEFFICIENTS"])
_PARAM_KEYS = frozenset(f.name for f in dataclasses.fields(TyreParams) if f.name != "source")
_SECTION_RE = re.compile(r"^\[\s*([A-Za-z0-9_]+)\s*\]$")
_ASSIGN_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$")
_TABLE_ROW_RE = re.compile(r"^[-+0-9.eE]+(\s+[-+0-9.eE]+)*$")
#: FITTYP values of the MF 5.x property files (5: MF 5.0/5.1, 6: MF 5.2 / PAC2002).
_MF5_FITTYP = (5, 6)


def _strip_comment(line: str) -> str:
    """Drop a ``$`` or ``!`` comment that is not inside a quoted string."""
    in_quote = False
    for i, ch in enumerate(line):
        if ch == "'":
            in_quote = not in_quote
        elif ch in "$!" and not in_quote:
            return line[:i]
    return line


def _parse_value(text: str) -> float | str:
    """A quoted string, or else a number; ValueError for anything else."""
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    return float(text)


def read_tir(path: str | os.PathLike[str]) -> TyreParams:
    """Read an MF 5.2 tyre property file into :class:`TyreParams`.

    Parameters
    ----------
    path : path-like
        The ``.tir`` file.

    Returns
    -------
    TyreParams
        With ``source`` set to ``str(path)``.

    Raises
    ------
    TirFileError
        Unreadable line, non-numeric value for a model key, duplicate key, missing
        keys (all listed), a non-MF-5.x ``FITTYP`` or the wrong sign convention; the
        message names the file and the line / key.

    Example
    -------
    >>> from importlib.resources import files
    >>> p = read_tir(files("roadsurface.simulator") / "data" / "c_class_205_55R16.tir")
    >>> p.pdy1
    1.0
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise TirFileError(f"{file}: cannot read tyre property file ({exc})") from exc
    values: dict[str, float] = {}
    lines_of: dict[str, int] = {}
    fittyp: tuple[float | str, int] | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).strip()
        if not line:
            continue
        if _SECTION_RE.match(line):
            continue
        if line.startswith("{") or _TABLE_ROW_RE.match(line):
            continue  # table header / row of a [SHAPE]-style table section: not used
        match = _ASSIGN_RE.match(line)
        if match is None:
            raise TirFileError(f"{file}:{lineno}: cannot parse line {raw.strip()!r}")
        key = match.group(1).lower()
        value_text = match.group(2)
        if key == "fittyp":
            try:
                fittyp = (_parse_value(value_text), lineno)
            except ValueError:
                fittyp = (value_text.strip(), lineno)
            continue
        if key not in _PARAM_KEYS:
            continue  # a key this model does not use
        if key in values:
            raise TirFileError(
                f"{file}:{lineno}: key {key.upper()} given twice (first on line {lines_of[key]})"
            )
        try:
            value = _parse_value(value_text)
        except ValueError:
            value = value_text.strip()
        if isinstance(value, str):
            raise TirFileError(
                f"{file}:{lineno}: key {key.upper()} needs a number, got {value_text.strip()!r}"
            )
        values[key] = value
        lines_of[key] = lineno
    if fittyp is not None and fittyp[0] not in _MF5_FITTYP:
        raise TirFileError(
            f"{file}:{fittyp[1]}: FITTYP = {fittyp[0]!r} is not a Magic Formula 5.x file "
            f"(expected one of {_MF5_FITTYP}); MF 6.x files are not supported"
        )
    missing = sorted(_PARAM_KEYS - _SCALING_KEYS - values.keys())
    if missing:
        raise TirFileError(
            f"{file}: missing MF 5.2 key(s): {', '.join(k.upper() for k in missing)}"
        )
    try:
        params = TyreParams(**values, source="")
    except TirFileError as exc:
        key = str(exc).split(" ", 1)[0].lower()
        where = f":{lines_of[key]}" if key in lines_of else ""
        raise TirFileError(f"{file}{where}: {exc}") from exc
    return dataclasses.replace(params, source=str(file))


def format_tir(params: TyreParams) -> str:
    """The text of a ``.tir`` file holding ``params`` (MF 5.2, FITTYP = 6)."""
    out = [
        "[MDI_HEADER]",
        "FILE_TYPE                = 'tir'",
        "FILE_VERSION             = 3.0",
        "FILE_FORMAT              = 'ASCII'",
        "$ written by roadsurface.simulator.tir.write_tir"
        + (f" from {params.source}" if params.source else ""),
        "[UNITS]",
        "LENGTH                   = 'meter'",
        "FORCE                    = 'newton'",
        "ANGLE                    = 'radians'",
        "MASS                     = 'kg'",
        "TIME                     = 'second'",
    ]
    for section, keys in TIR_SECTIONS.items():
        out.append(f"[{section}]")
        if section == "MODEL":
            out.append(f"{'FITTYP':<24} = 6")
        for key in keys:
            out.append(f"{key.upper():<24} = {getattr(params, key)!r}")
    return "\n".join(out) + "\n"


def write_tir(params: TyreParams, path: str | os.PathLike[str], force: bool = False) -> Path:
    """Write ``params`` as a ``.tir`` file atomically (refuses to overwrite unless ``force``).

    Floats are written with ``repr`` so :func:`read_tir` gives back equal values.
    """
    return write_text(path, format_tir(params), force=force)
