# The Monte Carlo study of saarti on Kubernetes: an Indexed Job of 8 pods, one shard each
# (`saarti montecarlo --shard auto`, K from JOB_COMPLETION_INDEX + 1), writing to a shared volume, and a
# merge Job that waits until every shard's manifest.json is on the volume. See deploy/README.md.
#
#   kubectl apply -f deploy/kubernetes/montecarlo.yaml
#   kubectl wait --for=condition=complete job/saarti-montecarlo-merge --timeout=1h
#   kubectl logs job/saarti-montecarlo-merge          # the table; the files are on the volume
#
# The image is built from deploy/docker/Dockerfile and pushed where the cluster pulls from; change
# `image:` below. To change the number of shards, change `completions`, `parallelism`, `--shards` and
# SHARDS together. Not run here (no cluster on the development machine); the `--shard auto` logic it
# relies on is tested (saarti/tests/montecarlo.rs).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: saarti-study
spec:
  accessModes: ["ReadWriteMany"] # every pod of the Job mounts it; needs a storage class that offers RWX
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: saarti-montecarlo
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2 # a failed shard is run again (Kubernetes >= 1.29); it rewrites the same files
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.com/saarti:0.1.0
          command: ["/bin/sh", "-c"]
          # JOB_COMPLETION_INDEX is set by the Job controller (0..completions-1)
          args:
            - >-
              exec saarti montecarlo --shard auto --shards 8 --runs-per-cell 100 --seed 2019 --jobs 2
              --out /study/shard-${JOB_COMPLETION_INDEX}
          resources:
            requests: { cpu: "2", memory: 1Gi }
            limits: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: study, mountPath: /study }
      volumes:
        - name: study
          persistentVolumeClaim: { claimName: saarti-study }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: saarti-montecarlo-merge
spec:
  backoffLimit: 2
  activeDeadlineSeconds: 7200 # give up when the shards do not all finish within 2 h
  template:
    spec:
      restartPolicy: Never
      initContainers:
        # a shard writes its manifest.json last, renamed into place whole, so its presence means the shard is done
        - name: wait-for-shards
          image: registry.example.com/saarti:0.1.0
          command: ["/bin/sh", "-c"]
          env:
            - { name: SHARDS, value: "8" }
          args:
            - >-
              until [ "$(ls /study/shard-*/manifest.json 2>/dev/null | wc -l)" -ge "$SHARDS" ]; do sleep 10; done
          volumeMounts:
            - { name: study, mountPath: /study }
      containers:
        - name: merge
          image: registry.example.com/saarti:0.1.0
          command: ["/bin/sh", "-c"]
          args:
            - exec saarti merge /study/shard-* --runs-per-cell 100 --seed 2019 --out /study
          volumeMounts:
            - { name: study, mountPath: /study }
      volumes:
        - name: study
          persistentVolumeClaim: { claimName: saarti-study }
