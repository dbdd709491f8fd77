"""SROS2 access control for the stack: the policy of each node's enclave, read from the
real graph (:mod:`.graph`) and written in the sros2 policy format (:mod:`.policy`)."""
