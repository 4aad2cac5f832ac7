//! Hand-written little-endian CDR encoding of the logged messages and their ros2msg schemas.
