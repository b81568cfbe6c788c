# A rayfile render on Kubernetes: N parts as an Indexed Job (JOB_COMPLETION_INDEX is
# the part number), parts on a shared volume, and a merge Job that waits for every
# part and writes the image. See docs/distributed.md.
#
#   kubectl apply -f scripts/k8s/render-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/rayfile-merge
#
# Before applying:
# - build an image with the rayfile binary on its PATH and set `image:` below (three
#   places);
# - put the scene (and its textures) on the volume under /work/scene/ (for example
#   with `kubectl cp` into a pod that mounts the claim);
# - the number of parts is 8: to change it, change `completions`, `parallelism` and
#   the three PARTS values;
# - RENDER (three places) names this render's folder on the volume; give each
#   render its own.
#
# A part pod that is evicted or preempted gets SIGTERM: rayfile saves its checkpoint
# and exits; the restarted container resumes from the checkpoint, so no finished pass
# is rendered twice. Only a part that finished writes its `.done` marker, and the
# merge starts when all of them exist.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: rayfile-work
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: rayfile-parts
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 24
  template:
    spec:
      restartPolicy: OnFailure
      # Time for rayfile to write its checkpoint after SIGTERM.
      terminationGracePeriodSeconds: 120
      containers:
        - name: render
          image: rayfile:latest
          env:
            - name: PARTS
              value: "8"
            - name: RENDER
              value: cornell
            - name: SCENE
              value: /work/scene/cornell.ray
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -e
              dir="/work/renders/$RENDER"
              i="$JOB_COMPLETION_INDEX"
              mkdir -p "$dir"
              rayfile render "$SCENE" --passes "$i/$PARTS" \
                -o "$dir/part-$i.rfpart" --checkpoint "$dir/part-$i.rfck" --quiet
              touch "$dir/part-$i.done"
          resources:
            requests:
              cpu: "4"
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: rayfile-work
---
apiVersion: batch/v1
kind: Job
metadata:
  name: rayfile-merge
spec:
  backoffLimit: 3
  template:
    spec:
      restartPolicy: OnFailure
      initContainers:
        # Kubernetes has no dependencies between Jobs: wait for every part's marker.
        - name: wait-for-parts
          image: rayfile:latest
          env:
            - name: PARTS
              value: "8"
            - name: RENDER
              value: cornell
          command: ["/bin/sh", "-c"]
          args:
            - |
              dir="/work/renders/$RENDER"
              while :; do
                n=0
                i=0
                while [ "$i" -lt "$PARTS" ]; do
                  [ -f "$dir/part-$i.done" ] && n=$((n + 1))
                  i=$((i + 1))
                done
                echo "$n of $PARTS parts done"
                [ "$n" -ge "$PARTS" ] && exit 0
                sleep 30
              done
          volumeMounts:
            - name: work
              mountPath: /work
      containers:
        - name: merge
          image: rayfile:latest
          env:
            - name: PARTS
              value: "8"
            - name: RENDER
              value: cornell
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -e
              dir="/work/renders/$RENDER"
              parts=""
              i=0
              while [ "$i" -lt "$PARTS" ]; do
                parts="$parts $dir/part-$i.rfpart"
                i=$((i + 1))
              done
              # Every part must be there and complete: the image is then the same,
              # byte for byte, as one machine rendering all the samples.
              rayfile merge --require-all $parts -o "$dir/image.exr"
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: rayfile-work
