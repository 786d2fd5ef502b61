# Prefect deployment for people who run a Prefect server and a worker:
#   prefect server start                                   # terminal 1
#   prefect work-pool create local --type process          # once
#   prefect deploy --name full-pipeline                    # from the repository root
#   prefect worker start --pool local                      # terminal 2
#   prefect deployment run full-pipeline/full-pipeline -p params_file=params.yaml
# Prefect 3 has no `prefect run`; without a server, `g2v run full-pipeline` is the way to run the flow.
name: gesture2vec-pipeline
prefect-version: 3.9.4

pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $PWD }}"

deployments:
  - name: full-pipeline
    entrypoint: flows/full_pipeline.py:full_pipeline
    description: ingest -> preprocess -> dae -> encode -> vqvae -> chunk -> translator -> generate -> evaluate
    parameters:
      params_file: params.yaml
      store: artifacts
    work_pool:
      name: local
