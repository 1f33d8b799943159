"""An abm strategy plug-in: the k-unanimity rule (abm_kunanimity.kunanimity)."""
