"""What every rlbam report is made of, shared by the study report (:mod:`rlbam.study.report`),
the profile comparison (:mod:`rlbam.cross_profile.experiment`) and the validation report
(:mod:`rlbam.validation.report`).

* :mod:`rlbam.reporting.document`: the document model (headings, paragraphs, bullet lists,
  tables, figures) and its two renderings, Markdown and a self-contained HTML page;
* :mod:`rlbam.reporting.numbers`: how numbers, p-values, percentages and the paper's quoted
  figures are written;
* :mod:`rlbam.reporting.figure_style`: the figures' resolution and matplotlib style;
* :mod:`rlbam.reporting.provenance`: the code version a report states.

Layer 1: may import :mod:`rlbam.files` only, so it imports nothing of :mod:`rlbam.study` or
:mod:`rlbam.validation`, and both can use it.
"""
