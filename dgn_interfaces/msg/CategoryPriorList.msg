# The EKG row for one target category, sorted by probability, highest first.
string target_category
CategoryPrior[] priors
# Revision of the EKG this row was read from (increases with each online update).
uint64 ekg_revision
