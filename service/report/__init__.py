"""What an answer looks like to a reader: the display rules (:mod:`.display`), the CLI's
tables (:mod:`.tables`), the figures (:mod:`.plots`, drawn for a request or a saved answer
by :mod:`.figures`) and the thesis's figures regenerated (:mod:`.thesis_figures`)."""
