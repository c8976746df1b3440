"""The CoSAM² controller: pure block logic (`blocks`) and one node per block."""
