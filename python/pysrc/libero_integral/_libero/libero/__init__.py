"""LIBERO's package name as `python -m libero_integral.as_libero` serves it: LIBERO's
`libero.libero` API on libero-integral's simulator. Not a LIBERO installation: it is on the path
only under that launcher."""
