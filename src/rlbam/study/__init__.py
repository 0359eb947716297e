"""The study: turning finished run results into statistics, figures and a report.

``rlbam.study.stats`` computes Tables II-V, the 95 % confidence intervals and the verdicts on
the paper's claims from stored run records (``rlbam.files.run_record.RunRecord``, read by their
fields); ``rlbam.study.figures`` draws Figs 2-7; ``rlbam.study.report`` writes ``report.md`` and a self-contained ``report.html``.
Nothing here trains a model or imports torch: it all works from stored results alone.

Layer 7: may import every layer below it except the runtime.
"""
