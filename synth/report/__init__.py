"""Reports: readable summaries, machine-readable output, figures and documents."""
