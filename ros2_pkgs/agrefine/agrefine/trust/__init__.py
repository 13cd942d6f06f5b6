"""Trust: signed messages between the nodes (:mod:`~agrefine.trust.signing`), the run every signed
document is bound to (:mod:`~agrefine.trust.run`) and the modules a problem file may run code from
(:mod:`~agrefine.trust.modules`)."""
