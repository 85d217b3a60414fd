"""`optima experiment`: the paper's comparisons declared as data (catalog/*.yaml), each variant x seed trained
through `optima train`'s local services, its best checkpoint evaluated, the results as the paper's tables."""
