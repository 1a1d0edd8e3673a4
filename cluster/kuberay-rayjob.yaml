# A KubeRay RayJob running the paper-scale sweep (KubeRay >= 1.5.1 for authOptions). Build and push the image of
# cluster/Dockerfile, replace YOUR_REGISTRY and YOUR_BUCKET, then:  kubectl apply -f cluster/kuberay-rayjob.yaml
# Results go to object storage (the pods' disks go with the job); credentials come from the pods' service account
# (IRSA / Workload Identity), never from this file.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: coevo-sweep-paper
spec:
  entrypoint: >-
    coevo sweep --config paper --set design.basis=/app/results/basis/basis.npz
    --out s3://YOUR_BUCKET/coevo/sweep-paper
  submissionMode: K8sJobMode
  shutdownAfterJobFinishes: true   # the cluster goes when the sweep ends; the results stay in the bucket
  ttlSecondsAfterFinished: 600
  activeDeadlineSeconds: 43200     # 12 h: a runaway sweep cannot bill forever
  rayClusterSpec:
    rayVersion: "2.60.0"
    # Token authentication: KubeRay creates a Secret with a random token and sets RAY_AUTH_MODE / RAY_AUTH_TOKEN in
    # every Ray container (and in the submitter).
    authOptions:
      mode: token
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"              # no candidate worker on the head; the driver (and its pretraining) runs here
      template:
        spec:
          serviceAccountName: coevo-results-writer
          containers:
            - name: ray-head
              image: YOUR_REGISTRY/coevo:0.1.0
              resources:
                requests: {cpu: "8", memory: 16Gi}
                limits: {cpu: "8", memory: 16Gi}
              ports:
                - {containerPort: 6379, name: gcs-server}
                - {containerPort: 8265, name: dashboard}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 2
        minReplicas: 0
        maxReplicas: 4
        rayStartParams: {}
        template:
          spec:
            serviceAccountName: coevo-results-writer
            containers:
              - name: ray-worker
                image: YOUR_REGISTRY/coevo:0.1.0
                resources:   # 16 paper workers of sweep.worker_cpus=2 per pod
                  requests: {cpu: "32", memory: 64Gi}
                  limits: {cpu: "32", memory: 64Gi}
