"""
Regenerate the synthetic impact-hammer test data of hammer_rig.yaml.

The "true rig" is hammer_rig.yaml with its engine mounts 20 % stiffer and
its pillow-block bearings b1, b2 10 % softer (:func:`perturbed_config`).
Its accelerances from a hammer blow on the engine block (y) to the three
sensors, 1-400 Hz every 0.5 Hz, get 2 % multiplicative and 0.2 %-of-RMS
additive complex Gaussian noise (seed 58) and are written as
hammer_measured.uff (dataset 58, m/s^2/N) and, for pb_y alone,
hammer_measured_pb_y.csv. Run: ``python test/data/make_hammer_data.py``.
"""
import os
import sys

import numpy as np
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, 'hammer_rig.yaml')
INPUT = 'engine_block:y'
OUTPUTS = ('pb_y', 'hub_y', 'block_y')
FREQUENCY_HZ = np.arange(1.0, 400.0 + 0.25, 0.5)
MOUNT_SCALE = 1.20
BEARING_SCALE = 0.90
PERTURBED_BEARINGS = ('b1', 'b2')
SEED = 58


def perturbed_config():
    """Return the true rig as a config dict (hammer_rig.yaml with the perturbation)."""
    from rotor_model.units import parse_quantity
    with open(CONFIG, encoding='utf-8') as fh:
        document = yaml.safe_load(fh)
    for body in document['bodies']:
        for mount in body['mounts']:
            mount['stiffness'] = {axis: MOUNT_SCALE * parse_quantity(value, 'N/m', axis)
                                  for axis, value in mount['stiffness'].items()}
    for bearing in document['bearings']:
        if bearing['name'] in PERTURBED_BEARINGS:
            bearing['k'] = {term: BEARING_SCALE * parse_quantity(value, 'N/m', term)
                            for term, value in bearing['k'].items()}
    return document


def measured_frfs():
    """Noisy accelerances (n_freq, n_out) of the true rig, as MeasuredFRF records."""
    from rotor_model.assembly import build_model
    from rotor_model.config import load_config
    from rotor_model.forced import frf
    from rotor_model.measured import MeasuredFRF
    model = build_model(load_config(perturbed_config()))
    clean = frf(model, INPUT, OUTPUTS, FREQUENCY_HZ, kind='accelerance')
    rng = np.random.default_rng(SEED)
    shape = clean.shape
    gain = 1 + 0.02 * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)
    rms = np.sqrt(np.mean(np.abs(clean) ** 2, axis=0))
    floor = 0.002 * rms * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape))
    noisy = clean * gain + floor / np.sqrt(2)
    return [MeasuredFRF(FREQUENCY_HZ, noisy[:, j], 'accelerance', name, INPUT, '')
            for j, name in enumerate(OUTPUTS)]


def main():
    """Write hammer_measured.uff and hammer_measured_pb_y.csv next to this file."""
    from rotor_model.measured import write_csv, write_uff
    frfs = measured_frfs()
    write_uff(os.path.join(HERE, 'hammer_measured.uff'), frfs,
              description='synthetic hammer test of the perturbed hammer_rig.yaml')
    write_csv(os.path.join(HERE, 'hammer_measured_pb_y.csv'), frfs[0])
    return 0


if __name__ == '__main__':
    sys.exit(main())
