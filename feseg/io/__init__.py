"""Files and pictures: XDMF/HDF5/CSV writers and readers, figures, time-series helpers."""
