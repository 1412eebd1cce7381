"""What every netCDF file of the project must satisfy (CF, MATLAB-readable text), read with netCDF4 (netCDF-C)."""

from __future__ import annotations

import re

import netCDF4
import numpy as np

from wingwatch.campaign.metric_labels import CF_UNITS
from wingwatch.results import CONVENTIONS

#: The ``units`` the files may give, each read by UDUNITS-2 (checked with cf_units): CF's of the metrics and sweep
#: coordinates, and the paper's m/s^2 of u.
UDUNITS = CF_UNITS | {"m/s^2"}


def assert_follows_cf(path) -> None:
    """The file ``path`` has the global ``Conventions``; every variable and coordinate a ``long_name``, and every
    number that is no flag ``units`` that UDUNITS reads (:data:`UDUNITS`) or else a ``comment`` (which says why it
    has none: its channels' units differ, or the model gives none); no
    coordinate a ``_FillValue``; ``flag_values`` are arrays of their variable's type; no text is a
    variable-length NC_STRING (netCDF4 gives ``str`` as its dtype), text is NC_CHAR; a CF time coordinate
    (``axis`` T or ``standard_name`` time) has units '<unit> since <epoch>' (CF-1.10 section 4.4), and the
    project's time coordinates are none: elapsed seconds (units s, no axis T), which xarray keeps as numbers."""
    with netCDF4.Dataset(path) as nc:
        assert nc.getncattr("Conventions") == CONVENTIONS, path
        named = {name for var in nc.variables.values() if "coordinates" in var.ncattrs()
                 for name in var.getncattr("coordinates").split()}
        coordinates = (set(nc.dimensions) & set(nc.variables)) | named
        assert coordinates, path
        for name, var in nc.variables.items():
            attrs = {key: var.getncattr(key) for key in var.ncattrs()}
            where = f"{path}: {name}"
            assert var.dtype is not str, f"{where} is an NC_STRING"
            assert isinstance(attrs.get("long_name"), str) and attrs["long_name"].strip(), f"{where} lacks long_name"
            if var.dtype.kind in "iuf" and "flag_values" not in attrs:
                assert attrs.get("units") in UDUNITS or ("units" not in attrs and attrs.get("comment")), \
                    f"{where}: units {attrs.get('units')!r}, comment {attrs.get('comment')!r}"
            if var.dtype.kind == "S":
                assert var.dtype == np.dtype("S1") and var.dimensions[-1] == f"{name}_strlen", where
            if "flag_values" in attrs:
                flags = attrs["flag_values"]
                assert isinstance(flags, np.ndarray) and flags.dtype == var.dtype, f"{where}: flag_values {flags!r}"
                assert len(attrs["flag_meanings"].split()) == flags.size, where
            if name in coordinates:
                assert "_FillValue" not in attrs, f"{where}: a coordinate with _FillValue"
            if attrs.get("axis") == "T" or attrs.get("standard_name") == "time":
                assert re.fullmatch(r"\w+ since \S.*", str(attrs.get("units", ""))), \
                    f"{where}: a CF time coordinate with units {attrs.get('units')!r}, not '<unit> since <epoch>'"
            if name in nc.dimensions and name.endswith("time"):
                assert "axis" not in attrs and attrs.get("units") == "s", f"{where}: {attrs}"
