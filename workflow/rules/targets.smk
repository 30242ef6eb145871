# Aggregate targets: one per family (everything that family needs), built from
# the per-stage file lists so a new stage only has to add its files here.


def family_files(fam):
    return [
        *expand("data/instances/{family}/{split}.parquet", family=[fam], split=SPLITS),
        *expand("data/demos/{family}/{teacher}.parquet", family=[fam], teacher=TEACHERS),
        *expand("data/models/{family}/{teacher}/base.pt", family=[fam], teacher=TEACHERS),
        *expand("data/results/{family}/{planner}.parquet", family=[fam], planner=PLANNERS),
    ]


for _fam in FAMILIES:

    rule:
        name:
            f"family_{_fam}"
        input:
            family_files(_fam),
