"""dlcc's benchmarks, beside the package they measure: `evaluator` (`dlcc bench`: the compiled path, `evaluate()`,
`evaluate_many`, CasADi's VM, numpy and Pinocchio on the same inputs, with its `spatial` part for a URDF arm and its
`optimiser` part for the NLP and IPOPT) and `sweep` (`dlcc sweep --bench`: designs per second). They write
reports/bench.* and reports/study_bench.json; the CLI's entries only parse the options and call them."""
