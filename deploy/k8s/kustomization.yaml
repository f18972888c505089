# Kustomize base for tells on Kubernetes: `kubectl apply -k deploy/k8s`.
# Overlays set the image, the worker replicas (the scaling knob) and real tokens.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
commonLabels:
  app.kubernetes.io/part-of: tells
resources:
  - coordinator.yaml
  - worker.yaml
  - dashboard.yaml
secretGenerator:
  - name: tells-tokens
    files:
      - auth.txt=auth.example.txt
      - worker-token=worker-token.example.txt
generatorOptions:
  disableNameSuffixHash: false
images:
  - name: tells
    newName: tells
    newTag: latest
