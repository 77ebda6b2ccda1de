"""Pure numerical core of the ground side: arrays in, arrays out; no sockets, clocks or globals."""
