"""Trust: signed messages between the nodes (:mod:`~agrefine.trust.signing`) and the modules a problem
file may run code from (:mod:`~agrefine.trust.modules`)."""
