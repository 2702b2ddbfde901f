"""Analysis: spectra, order tracking, resonances, the model prediction and the comparator."""
