"""Control: MPC rebalancing of idle shuttles and SFL IV idle-stop relocation."""
