#!/usr/bin/python3
"""How good can one layer of prisms be? For a shell written with --inner, compares every
prism's right-prism bound (a right prism over the same input triangle at the same mean
height, its best split) with the tets it actually has, and breaks the poor ones down by the
prism's top/bottom size, shear and top tilt. Used for docs/RESULTS.md ('One layer').

usage: scripts/prism_bound.py SURFACE.obj INNER.obj SHELL.vtu
   (shellmesh SURFACE.obj -o SHELL.vtu --inner INNER.obj; one layer)
"""
import os, sys, itertools
import numpy as np
import meshio
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "bench"))
from tet_quality import min_dihedral   # noqa: E402 (the project's independent quality code)
from tools import read_obj             # noqa: E402


def load_obj(p):
    v, t = read_obj(p)
    return np.array(v, dtype=float), np.array(t, dtype=int)


def mindih(P):
    """Smallest dihedral angle (degrees) of the tets P, shape (n, 4, 3)."""
    return min_dihedral(P.reshape(-1, 3), np.arange(4 * len(P)).reshape(-1, 4))


# ideal right prism, equilateral edge 1, height r: best of the 6 splits
def f(r):
    tri=np.array([[0,0,0],[1,0,0],[0.5,np.sqrt(3)/2,0]])
    P=np.vstack([tri,tri+[0,0,r]])
    best=0
    for perm in itertools.permutations(range(3)):
        a,b,c=perm
        tets=[(a,b,c,a+3),(b,c,a+3,b+3),(c,a+3,b+3,c+3)]
        q=mindih(np.array([[P[i] for i in t] for t in tets])).min()
        best=max(best,q)
    return best
rs=np.exp(np.linspace(np.log(0.01),np.log(100),400)); fs=np.array([f(r) for r in rs])
V,T=load_obj(sys.argv[1]); W,T2=load_obj(sys.argv[2])
e=(np.linalg.norm(V[T[:,0]]-V[T[:,1]],axis=1)+np.linalg.norm(V[T[:,1]]-V[T[:,2]],axis=1)+np.linalg.norm(V[T[:,2]]-V[T[:,0]],axis=1))/3
h=np.linalg.norm(W-V,axis=1)[T].mean(1)
r=h/e; ideal=np.interp(np.log(np.maximum(r,1e-6)),np.log(rs),fs)
m=meshio.read(sys.argv[3]); tets=m.cells_dict['tetra']; tri=m.cell_data_dict['triangle']['tetra']
q=mindih(m.points[tets])
print("prisms %d  h/e median %.2f  p90 %.2f  share r>10 %.1f%%  r<0.1 %.1f%%"%(len(T),np.median(r),np.percentile(r,90),100*(r>10).mean(),100*(r<0.1).mean()))
print("f(r) at 0.1,0.3,1,2,5,10,20:",[round(float(np.interp(np.log(x),np.log(rs),fs)),1) for x in (0.1,0.3,1,2,5,10,20)])
print("ideal bound: prisms whose best right split <1/5/10 deg: %.2f/%.2f/%.2f %%"%tuple(100*(ideal<x).mean() for x in (1,5,10)))
print("actual tets <1/5/10: %.2f/%.2f/%.2f %%  median %.1f"%(100*(q<1).mean(),100*(q<5).mean(),100*(q<10).mean(),np.median(q)))
# actual tets below 5 whose prism ideal is >= 10
bad=q<5; idt=ideal[tri]
print("tets<5 with ideal>=10 (fixable by shape): %.2f %% of tets; with ideal<5: %.2f %%"%(100*(bad&(idt>=10)).mean(),100*(bad&(idt<5)).mean()))
et=(np.linalg.norm(W[T[:,0]]-W[T[:,1]],axis=1)+np.linalg.norm(W[T[:,1]]-W[T[:,2]],axis=1)+np.linalg.norm(W[T[:,2]]-W[T[:,0]],axis=1))/3
s=et/e
n=np.cross(V[T[:,1]]-V[T[:,0]],V[T[:,2]]-V[T[:,0]]); n/=np.linalg.norm(n,axis=1)[:,None]
d=W[T].mean(1)-V[T].mean(1)
hn=-(d*n).sum(1)  # inward along normal (outward normal assumed)
sh=np.linalg.norm(d+hn[:,None]*n,axis=1)/np.maximum(np.abs(hn),1e-12)
# top triangle orientation vs bottom
nt=np.cross(W[T[:,1]]-W[T[:,0]],W[T[:,2]]-W[T[:,0]]); cosang=(nt*n).sum(1)/np.maximum(np.linalg.norm(nt,axis=1),1e-300)
pq=np.full(len(T),180.0); np.minimum.at(pq,tri,q)
for name,arr,bins in (("top/bottom size",s,[0,0.1,0.25,0.5,0.75,1.5,100]),("shear",sh,[0,0.25,0.5,1,2,1e9]),("top normal cos",cosang,[-1,0,0.5,0.8,0.95,1.01])):
    print(name)
    for lo,hi in zip(bins[:-1],bins[1:]):
        sel=(arr>=lo)&(arr<hi)
        if sel.sum()==0: continue
        print("  [%g,%g): prisms %.1f%%  share with a tet<5: %.1f%%  share of all bad prisms %.1f%%"%(lo,hi,100*sel.mean(),100*(pq[sel]<5).mean(),100*(sel&(pq<5)).sum()/max(1,(pq<5).sum())))
# exact right-prism bound over the real bottom triangle at the real mean height
B=V[T]; Tp=B-hn[:,None,None]*n[:,None,:]*0+(-h)[:,None,None]*n[:,None,:]
P6=np.concatenate([B,Tp],axis=1)
bestq=np.zeros(len(T)); allq=[]
for perm in itertools.permutations(range(3)):
    a,b,c=perm
    tets6=[(a,b,c,a+3),(b,c,a+3,b+3),(c,a+3,b+3,c+3)]
    qs=np.stack([mindih(P6[:,list(t)]) for t in tets6],1)
    bestq=np.maximum(bestq,qs.min(1))
    allq.append(qs)
# share of tets below x if each prism took its best split
print("right prism over real base, best split: prisms with min<1/5/10: %.2f/%.2f/%.2f %%"%tuple(100*(bestq<x).mean() for x in (1,5,10)))
print("  median prism min %.1f"%np.median(bestq))
