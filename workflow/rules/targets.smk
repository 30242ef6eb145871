# Aggregate targets: one per family (everything that family needs), built from
# the per-stage file lists so a new stage only has to add its files here.


for _fam in FAMILIES:

    rule:
        name:
            f"family_{_fam}"
        input:
            family_files(_fam),
