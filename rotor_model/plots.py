"""Campbell diagram plot (report figs. 18 and 22) and shared figure helpers."""
import os
import textwrap
from typing import Optional, TYPE_CHECKING, Union

import matplotlib.pyplot as plt
from rotor_model.errors import RotorModelError

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from rotor_model.results import CampbellResult

FAMILY_COLOURS = {'lateral': 'tab:blue', 'torsional': 'tab:red', 'axial': 'tab:green',
                  'body': 'tab:purple', 'coupled': 'tab:orange', 'rigid': 'grey'}
WHIRL_STYLES = {'forward': '-', 'backward': '--', 'none': '-.'}


def wrapped(title: str, width: int = 90) -> str:
    """Return ``title`` broken into lines of at most ``width`` characters (long rig names)."""
    return '\n'.join(textwrap.fill(line, width) for line in str(title).split('\n'))


def plot_campbell(result: 'CampbellResult', path: Union[str, os.PathLike],
                  title: str = '') -> None:
    """
    Write the Campbell diagram of a CampbellResult to ``path`` (PNG).

    Tracked modes coloured by family, line style by whirl (solid forward,
    dashed backward, dash-dot none); order lines; the operating range
    shaded; critical speeds circled (red inside the API 684 margin, black
    outside it); instability onsets marked with a cross and named in the
    legend, which sits to the right of the axes, off the data.
    """
    fig, ax = plt.subplots(figsize=(12, 6.5), dpi=110)
    rpm = result.speeds_rpm
    top = 0.0
    for mode in result.modes:
        if mode.family == 'rigid':
            continue
        ax.plot(rpm, mode.frequency_hz, WHIRL_STYLES.get(mode.whirl, '-'),
                color=FAMILY_COLOURS.get(mode.family, 'black'), lw=1.6)
        top = max(top, float(mode.frequency_hz.max()))
    top = 1.1 * top if top > 0 else 100.0
    for order in result.orders:
        ax.plot(rpm, order * rpm / 60.0, color='black', lw=0.8, alpha=0.6)
        x_end = min(rpm[-1], top * 60.0 / order)
        # Right-aligned above the line's end, inside the axes: never under the legend.
        ax.annotate(f'{order:g}X', (x_end, order * x_end / 60.0), fontsize=8,
                    xytext=(-2, 2), textcoords='offset points', ha='right', va='bottom')
    low, high = result.operating_range_rpm
    ax.axvspan(low, high, color='gold', alpha=0.15)
    for c in result.critical_speeds:
        ax.plot(c.rpm, c.frequency_hz, 'o', mfc='none', mec=_critical_colour(c), ms=7)
    for onset in result.instability_onsets:
        ax.plot(onset.rpm, onset.frequency_hz, 'X', color='crimson', ms=10)
        ax.axvline(onset.rpm, color='crimson', lw=0.8, ls=':')
    ax.legend(handles=_campbell_legend(result), loc='upper left', bbox_to_anchor=(1.01, 1.0),
              fontsize=8, borderaxespad=0.0)
    ax.set_xlim(rpm[0], rpm[-1])
    ax.set_ylim(0, top)
    ax.set_xlabel('reference shaft speed (rpm)')
    ax.set_ylabel('natural frequency (Hz)')
    ax.set_title(wrapped(f'Campbell diagram — {title}' if title else 'Campbell diagram', 110))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def _critical_colour(c):
    return 'red' if c.required_margin_pct > 0 and c.actual_margin_pct < c.required_margin_pct \
        else 'black'


def _campbell_legend(result):
    """Legend handles: every family, whirl style and marker the plot uses."""
    drawn = [m for m in result.modes if m.family != 'rigid']
    handles = [plt.Line2D([], [], color=col, lw=2, label=fam) for fam, col in
               FAMILY_COLOURS.items() if any(m.family == fam for m in drawn)]
    handles += [plt.Line2D([], [], color='black', ls=ls,
                           label='no whirl (planar or non-lateral)' if w == 'none'
                           else f'{w} whirl')
                for w, ls in WHIRL_STYLES.items() if any(m.whirl == w for m in drawn)]
    handles.append(plt.Line2D([], [], color='black', lw=0.8, alpha=0.6, label='order lines'))
    handles.append(plt.matplotlib.patches.Patch(color='gold', alpha=0.3,
                                                label='operating range'))
    colours = {_critical_colour(c) for c in result.critical_speeds}
    if 'red' in colours:
        handles.append(plt.Line2D([], [], marker='o', ls='', mfc='none', mec='red',
                                  label='critical inside API 684 margin'))
    if 'black' in colours:
        handles.append(plt.Line2D([], [], marker='o', ls='', mfc='none', mec='black',
                                  label='critical outside API 684 margin'))
    for onset in result.instability_onsets:
        handles.append(plt.Line2D([], [], marker='X', ls=':', color='crimson',
                                  label=wrapped(f'mode {onset.mode_index} unstable above '
                                                f'{onset.rpm:.0f} rpm ({onset.mechanism})',
                                                32)))
    return handles


def save_figure(fig: 'Figure', path: Union[str, os.PathLike],
                dpi: Optional[float] = None) -> None:
    """Save ``fig`` as PNG and close it; an unwritable path is a RotorModelError."""
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as err:
        raise RotorModelError(f'{path}: cannot write the plot ({err.strerror})') from None
    finally:
        plt.close(fig)
