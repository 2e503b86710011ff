"""cadlink: exact collision detection between solids of analytic surface entities.

The geometry lives in :mod:`entities`, the detector in :mod:`detector`;
this package holds the file formats and the command line.
"""

__version__ = "0.1.0"
