"""
Test correlation: measured against computed FRFs (report section 3, fig. 15).

Measured resonance peaks (prominence threshold) are paired one-to-one with
the peaks of the computed FRF on the same grid, and each computed peak with
a model mode of eq. 11 at the test speed, giving frequency errors per mode.
Both steps use the shared :func:`rotor_model.pairing.pair` (one-to-one,
within ``max_error_pct``); with two or more outputs the second also compares
shapes: the MAC between the quadrature part of the measured FRFs across the
outputs at the peak (which a resonance makes proportional to its mode shape:
quadrature peak picking) and each mode's shape at the outputs. The
FRF shape correlation is FRAC = |Σ H_m*·H_a|² / (Σ|H_m|²·Σ|H_a|²) over the
common frequency points (1 for identical shapes, any scaling ignored).
"""
from dataclasses import dataclass, field
from typing import Any, TYPE_CHECKING

import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.forced import frf, FRF_UNITS, output_matrix, pick_peaks
from rotor_model.measured import overlap_mask
from rotor_model.modal import mac
from rotor_model.pairing import pair

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel

# The part of an FRF in quadrature with the force (receptance phase -90 deg at resonance):
# imaginary for receptance and accelerance (-omega^2 H), real for mobility (i omega H).
_RESONANT_PART = {'receptance': np.imag, 'mobility': np.real, 'accelerance': np.imag}


@dataclass
class PeakPair:
    """
    One measured resonance and its model mode.

    Frequencies in Hz; ``error_pct`` = 100·(mode − measured)/measured;
    ``outputs`` the sensors showing the peak; ``mode_index``/``family``/
    ``whirl`` of the paired eq. 11 mode (None/'' when unpaired).
    """

    measured_hz: float
    model_peak_hz: float
    mode_hz: float
    error_pct: float
    mode_index: object
    family: str
    whirl: str
    outputs: list = field(default_factory=list)


@dataclass
class CorrelationResult:
    """
    Measured and computed FRFs of one input and their correlation.

    ``frequency_hz`` maps each output to its (n,) grid; ``measured`` and
    ``computed`` to complex (n,) arrays in SI of ``kind``; ``frac`` to
    FRAC in [0, 1]; ``pairs`` lists :class:`PeakPair` sorted by measured
    frequency; ``unpaired_hz`` measured peaks no model peak explains.
    """

    kind: str
    speed_rpm: float
    input_dof: str
    outputs: list
    frequency_hz: dict
    measured: dict
    computed: dict
    frac: dict
    pairs: list
    unpaired_hz: list

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no FRF arrays)."""
        return {
            'speed_rpm': self.speed_rpm, 'kind': self.kind, 'input': self.input_dof,
            'frac': self.frac, 'unpaired_measured_hz': self.unpaired_hz,
            'pairs': [{'measured_hz': p.measured_hz, 'model_peak_hz': p.model_peak_hz,
                       'mode_hz': p.mode_hz, 'error_pct': p.error_pct,
                       'mode_index': p.mode_index, 'family': p.family, 'whirl': p.whirl,
                       'outputs': p.outputs} for p in self.pairs],
        }


def frac(measured: np.ndarray, computed: np.ndarray) -> float:
    """Frequency response assurance criterion of two complex (n,) FRFs."""
    hm = np.asarray(measured, dtype=complex)
    ha = np.asarray(computed, dtype=complex)
    denominator = np.vdot(hm, hm).real * np.vdot(ha, ha).real
    if denominator == 0:
        raise RotorModelError('FRAC: an FRF is identically zero')
    return float(abs(np.vdot(hm, ha)) ** 2 / denominator)


def _model_modes(model, speed_rad_s, f_max_hz):
    """Non-rigid eq. 11 modes up to 1.2·f_max (asks the core for more until covered)."""
    from rotor_model.modal import modes
    count = 12
    while True:
        found = modes(model, speed=speed_rad_s, count=min(count, model.ndof))
        flexible = [m for m in found if not m.is_rigid]
        if count >= model.ndof or (found and found[-1].frequency_hz > 1.2 * f_max_hz):
            return flexible
        count *= 2


def _merge_peaks(per_output, tolerance_pct):
    """Merge (output, measured_hz, model_hz) peaks seen by several sensors."""
    merged = []
    for output, fm, fa in sorted(per_output, key=lambda p: p[1]):
        if merged and abs(fm / np.median(merged[-1]['fm']) - 1) * 100 <= tolerance_pct:
            merged[-1]['fm'].append(fm)
            merged[-1]['fa'].append(fa)
            merged[-1]['outputs'].append(output)
        else:
            merged.append({'fm': [fm], 'fa': [fa], 'outputs': [output]})
    return merged


def correlate(model: 'RotorModel', measured: list, input_dof: str, outputs: list,
              speed_rad_s: float = 0.0, prominence_db: float = 6.0, floor_db: float = 40.0,
              max_error_pct: float = 15.0,
              freq_range_hz: tuple | None = None, merge_pct: float = 2.0) -> CorrelationResult:
    """
    Correlate measured FRFs of one input with the model.

    measured: list of :class:`rotor_model.measured.MeasuredFRF`, one per
    name in ``outputs`` (sensor names or 'STATION:DIR'), all of one kind;
    input_dof: where the hammer struck ('STATION:DIR', sensor or index);
    speed_rad_s: running speed of the test (0 for a hammer test);
    freq_range_hz: optional (f_min, f_max) band, which must overlap the
    measured grids. The model FRF is computed on each measured grid.
    Peaks: see :func:`rotor_model.forced.pick_peaks` for ``prominence_db``
    and ``floor_db``; peaks of several sensors within ``merge_pct`` are one
    resonance; pairs farther apart than ``max_error_pct`` are rejected.
    """
    kinds = {m.kind for m in measured}
    if len(kinds) != 1:
        raise RotorModelError(f'measured FRFs mix kinds {sorted(kinds)}; give one kind')
    kind = kinds.pop()
    if len(measured) != len(outputs):
        raise RotorModelError(f'{len(measured)} measured FRFs for {len(outputs)} outputs')
    grids, data = {}, {}
    for name, m in zip(outputs, measured):
        mask = np.ones(m.frequency_hz.size, dtype=bool)
        if freq_range_hz is not None:
            mask = overlap_mask(m.frequency_hz, *freq_range_hz, where=f'{m.source} ({name})')
        mask &= m.frequency_hz > 0
        grids[name] = m.frequency_hz[mask]
        data[name] = m.values[mask]
    computed = {}
    for name in outputs:
        computed[name] = frf(model, input_dof, [name], grids[name], speed_rad_s, kind)[:, 0]
    f_max = max(g[-1] for g in grids.values())
    flexible = _model_modes(model, speed_rad_s, f_max)
    mode_hz = np.array([m.frequency_hz for m in flexible])
    found = []
    for name in outputs:
        fm, _ = pick_peaks(grids[name], data[name], prominence_db, floor_db)
        fa, _ = pick_peaks(grids[name], computed[name], prominence_db, floor_db)
        matched = pair(fm, fa, max_error_pct).predicted_for() if fm.size and fa.size else {}
        found.extend((name, fm[i], fa[matched[i]] if i in matched else np.nan)
                     for i in range(fm.size))
    groups = _merge_peaks(found, merge_pct)
    model_peak = np.array([np.median([f for f in g['fa'] if np.isfinite(f)])
                           if np.any(np.isfinite(g['fa'])) else np.nan for g in groups])
    explained = np.flatnonzero(np.isfinite(model_peak))
    shapes = None
    if len(outputs) > 1 and explained.size:
        # Deflection shape at each peak against each mode's shape at the sensors: only the
        # quadrature part (Ewins, quadrature peak picking). At resonance a lightly damped mode
        # responds 90 deg from the force, while the other modes' off-resonance response and the
        # driving point's residual are nearly in phase and would dominate the raw ODS.
        ods = _RESONANT_PART[kind](np.array(
            [[data[n][np.argmin(np.abs(grids[n] - np.median(groups[g]['fm'])))]
              for n in outputs] for g in explained]))
        at_sensors = output_matrix(model, outputs) @ np.column_stack(
            [m.shape for m in flexible])
        shapes = mac(ods.T, at_sensors)
    to_mode = {}
    if explained.size and mode_hz.size:
        to_mode = {int(explained[i]): j for i, j in pair(
            model_peak[explained], mode_hz, max_error_pct, mac=shapes).predicted_for().items()}
    pairs, unpaired = [], []
    for g, group in enumerate(groups):
        measured_hz = float(np.median(group['fm']))
        if g not in to_mode:
            unpaired.append(measured_hz)
            continue
        mode = flexible[to_mode[g]]
        pairs.append(PeakPair(measured_hz, float(model_peak[g]), float(mode.frequency_hz),
                              100.0 * (mode.frequency_hz - measured_hz) / measured_hz,
                              int(mode.index),
                              mode.family, mode.whirl, sorted(set(group['outputs']))))
    return CorrelationResult(
        kind=kind, speed_rpm=round(float(speed_rad_s) * 30 / np.pi, 9),
        input_dof=str(input_dof), outputs=list(outputs), frequency_hz=grids, measured=data,
        computed=computed, frac={n: frac(data[n], computed[n]) for n in outputs},
        pairs=pairs, unpaired_hz=unpaired)


def format_table(result: CorrelationResult) -> str:
    """Plain-text correlation table: one row per measured peak, then FRAC."""
    lines = [f'{"measured Hz":>12} {"model Hz":>10} {"error %":>8} {"mode":>5} '
             f'{"family":<10} {"whirl":<9} outputs']
    for p in result.pairs:
        lines.append(f'{p.measured_hz:12.2f} {p.mode_hz:10.2f} {p.error_pct:8.2f} '
                     f'{p.mode_index:5d} {p.family:<10} {p.whirl:<9} {",".join(p.outputs)}')
    for f in result.unpaired_hz:
        lines.append(f'{f:12.2f} {"-":>10} {"-":>8} {"-":>5} {"unpaired":<10}')
    lines.append('')
    lines.extend(f'FRAC {name}: {value:.3f}' for name, value in result.frac.items())
    return '\n'.join(lines)


def measured_peaks_document(result: CorrelationResult, source: str = '') -> dict[str, Any]:
    """
    Measured peak frequencies for ``rotor-model calibrate --measured``.

    ``{"speed_rpm", "source", "measured": [{"frequency_hz", "family",
    "model_hz", "mode_index"}], "unmatched": [{"frequency_hz"}]}``: the
    paired peaks with family, frequency and index of their model mode; the
    peaks no mode explains under ``unmatched``, which calibrate never reads
    (as the replay's ``--calibrate-out``): a peak without its mode would be
    fitted to whatever mode is nearest.
    """
    peaks = [{'frequency_hz': round(p.measured_hz, 4), 'family': p.family,
              'model_hz': round(p.mode_hz, 4), 'mode_index': p.mode_index}
             for p in result.pairs]
    peaks.sort(key=lambda p: p['frequency_hz'])
    document = {'speed_rpm': result.speed_rpm, 'source': source, 'measured': peaks}
    if result.unpaired_hz:
        document['unmatched'] = [{'frequency_hz': round(f, 4)} for f in sorted(result.unpaired_hz)]
    return document


def plot_overlay(result: CorrelationResult, path: str) -> None:
    """
    Measured and computed FRF magnitude and phase per output (fig. 15 style), PNG.

    Paired peaks are marked on the magnitude curves.
    """
    from rotor_model.plots import plt, save_figure
    n = len(result.outputs)
    fig, axes = plt.subplots(2, n, figsize=(6.5 * n, 6.5), sharex='col', squeeze=False,
                             gridspec_kw={'height_ratios': [3, 1]})
    unit = FRF_UNITS[result.kind]
    for col, name in enumerate(result.outputs):
        f = result.frequency_hz[name]
        mag, pha = axes[0, col], axes[1, col]
        mag.semilogy(f, np.abs(result.measured[name]), color='0.45', lw=1.0,
                     label='experimental')
        mag.semilogy(f, np.abs(result.computed[name]), color='tab:blue', lw=1.6,
                     label='FEM model')
        for p in result.pairs:
            if name in p.outputs:
                mag.axvline(p.measured_hz, color='tab:red', lw=0.6, ls=':')
                mag.annotate(f'{p.measured_hz:.0f}/{p.mode_hz:.0f} Hz', (p.measured_hz, 1),
                             xycoords=('data', 'axes fraction'), rotation=90, va='top',
                             ha='right', fontsize=7, color='tab:red')
        mag.set_title(f'{name} / {result.input_dof}  (FRAC {result.frac[name]:.2f})', fontsize=9)
        mag.set_ylabel(f'|{result.kind}| [{unit}]')
        mag.grid(True, which='both', alpha=0.3)
        mag.legend(fontsize=8, loc='lower left')
        pha.plot(f, np.degrees(np.angle(result.measured[name])), color='0.45', lw=1.0)
        pha.plot(f, np.degrees(np.angle(result.computed[name])), color='tab:blue', lw=1.4)
        pha.set_ylim(-180, 180)
        pha.set_yticks([-180, -90, 0, 90, 180])
        pha.set_ylabel('phase [deg]')
        pha.set_xlabel('frequency [Hz]')
        pha.grid(True, alpha=0.3)
    fig.suptitle(f'Frequency response, model vs test (speed {result.speed_rpm:.0f} rpm)')
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
